"""hiddenkin: articulation beliefs, flow-conditioned policies and a MuJoCo benchmark."""

__version__ = "0.1.0"
