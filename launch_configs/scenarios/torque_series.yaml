# Torque from a measured (here: made-up) gust record, read relative to this file.
description: a gust from a CSV time series, starting at 0.5 s
seed: 1
duration_s: 4.0
timeline:
  - torque_series: { at_s: 0.5, file: gust.csv, time_column: t_s, torque_column: torque_n_m }
