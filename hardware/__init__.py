"""Hardware layer: interfaces (Base, Torso, CameraRig), drivers, safety, and robot.yaml."""
