"""microrobot: a MuJoCo simulator of a linear-motor microassembly robot.

Physics (LuGre friction, force ripple, calibrated stiff contact) and control
live in plain modules; `microrobot.kernel.sim` owns the per-step loop; the recorder
(`microrobot.recording.recorder`) is the only module that imports Rerun.
"""
__version__ = "0.1.0"
