"""The sideways-sliding ``door_slides`` ArticuRiddle doors: which students open them
(``focus``) and where their hand goes while it holds one (``probe``)."""
