# The paper's dual VSM study on the WSCC 9-bus system (Sec. III-A): the dual ordering (active
# power drives ln e, reactive power the angle), six diagonal entries sampled log-uniformly over
# [0.01, 100]; sustained +-0.5 pu (P and Q) load step at bus 5, t = 1 s.
#
# Base point (preset "dvsm", campaigns/presets.py; pu of the device base): a configuration
# found stable by a Monte Carlo run of this model (about 0.5 % of random draws are). All six
# diagonal entries are sampled, so only the zero couplings stay fixed:
#   M = [[0.03, 0], [0, 0.08]]   M11, M22 sampled; M12 = M21 = 0
#   D = [[1.8, 0], [0, 0.36]]    D11, D22 sampled; D12 = D21 = 0
#   K = [[15, 0], [0, 2.6]]      K11, K22 sampled (K22 > 0: the dual needs angle stiffness);
#                                K12 = K21 = 0
#   dual = true
# The paper took its dVSM base from the best configuration of an earlier campaign; to do the
# same, add  gsc: {preset: dvsm, base_from: {campaign: <ID>, rank: 1}}.
name: dvsm
grid:
  case: wscc9
  replace_generators: true
gsc:
  preset: dvsm
  dual: true
parameters:
  - {name: M11, distribution: log_uniform, low: 0.01, high: 100}
  - {name: M22, distribution: log_uniform, low: 0.01, high: 100}
  - {name: D11, distribution: log_uniform, low: 0.01, high: 100}
  - {name: D22, distribution: log_uniform, low: 0.01, high: 100}
  - {name: K11, distribution: log_uniform, low: 0.01, high: 100}
  - {name: K22, distribution: log_uniform, low: 0.01, high: 100}
ties: {}
sampling:
  method: random
contingency:
  # the paper's event: sign(+-1) * (0.5 + 0.5j) pu system base at bus 5, sign drawn per run
  - {type: load_step, bus: 5, p: 0.5, q: 0.5, sign: random, time: 1.0}
simulation: {t_end: 20.0, dt: 0.01, adaptive: false, screen_eigen: true}
criteria: {eps_rho: 1.0e-10, eps_omega: 1.0e-10, window_s: 1.0, t_min: 0.01, check_limits: true}
weights: {t_omega: 1.0, t_rho: 1.0, s_omega: 1.0, s_v: 1.0}
n_realisations: 20000
seed: 1
chunk_size: 1000
