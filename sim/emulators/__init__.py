"""Device emulators (CANopen CiA 402 wheel drives, serial torso controller) for the simulated robot."""
