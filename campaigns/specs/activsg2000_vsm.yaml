# The paper's VSM Monte Carlo on a public 2000-bus grid (issue 12): ACTIVSg2000 (built-in
# case activsg2000; docs/study.md). Every unit with a machine record (GENROU/GENSAL) becomes a GSC
# converter rated as the machine it replaces (grid.replace: synchronous); the wind and solar
# plants without dynamic records stay constant-power injections. The event is the loss of the
# largest infeed at t = 1 s. The sampled parameters, their ranges and the base point are those of
# the WSCC preset `vsm` (campaigns/specs/vsm.yaml, campaigns/presets.py), so the two
# grids' results compare parameter by parameter. Each realisation takes tens of seconds on this
# grid: the chunks are small so that dask balances them.
name: activsg2000_vsm
grid:
  case: activsg2000
  replace_generators: true
  replace: synchronous
  renewables: constant-power
gsc:
  preset: vsm
  # the filter in pu of each converter's rating (x_f 0.05, b_f 1.5e-4: the paper's filter on
  # WSCC's 128 MVA, 13.8 kV converter): the paper's 0.2 mH at this grid's 230 and 500 kV
  # generator buses is 1e-4 pu or less and fails criterion 3 everywhere (docs/study.md)
  filter: {per_unit: true}
parameters:
  - {name: M22, distribution: log_uniform, low: 0.01, high: 100}
  - {name: D22, distribution: log_uniform, low: 0.01, high: 100}
  - {name: D11, distribution: log_uniform, low: 0.01, high: 100}
  - {name: K11, distribution: log_uniform, low: 0.01, high: 100}
ties: {}
sampling:
  method: random
contingency:
  - {type: largest_infeed_trip, n: 1, time: 1.0}
simulation: {t_end: 20.0, dt: 0.01, adaptive: false, screen_eigen: true}
criteria: {eps_rho: 1.0e-10, eps_omega: 1.0e-10, window_s: 1.0, t_min: 0.01, check_limits: true}
weights: {t_omega: 1.0, t_rho: 1.0, s_omega: 1.0, s_v: 1.0}
n_realisations: 200
seed: 1
chunk_size: 2
