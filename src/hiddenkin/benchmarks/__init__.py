"""Speed measurements behind `hiddenkin bench`."""
