"""Plant physics that MuJoCo does not provide: LuGre friction, force ripple, contact calibration."""
