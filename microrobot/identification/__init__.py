"""Friction and ripple identification: the experiments that excite one stage, and the fits that turn
their data into the layout's LuGre and ripple parameters (`microrobot identify`, docs/identify.md).

  experiment.py  the `[identify]` scenario keys and the phases of each experiment (the task plans them)
  data.py        reading run directories and logger files, column mapping, input checks, velocity
  confidence.py  95 % intervals from a least-squares fit's Jacobian
  ripple.py      A_r1, A_r2, omega from a slow constant-velocity run over several magnet pitches
  stribeck.py    F_c, F_s, v_s, sigma_2 from steady constant-velocity plateaus
  presliding.py  sigma_0, sigma_1 from small sine motions inside presliding (a time-domain fit)
  identify.py    the stages in order, the JSON result, the TOML sections, the figure
"""
