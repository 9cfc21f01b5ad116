"""What every arm controller does, whatever the design: move, see, grasp, follow key-frame plans."""
