"""Edge-handle holds that fail: the teacher's phases along a student's episode, its action
edited or handed to the teacher (``results/manipulation_cpu/edge_handles/README.md``)."""
