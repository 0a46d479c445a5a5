"""The simulated world between kernel calls: the part in play, the resting parts as obstacles, the chuck frame as it truly is (for the physics, the scorers and the recorder; never for the robot)."""
