# The paper's coupled VSM study on the WSCC 9-bus system (Sec. III-A): the VSM with symmetric
# damping couplings D12 = D21, D12 sampled log-uniformly over [0.01, 100] and D21 tied to it;
# sustained +-0.5 pu (P and Q) load step at bus 5, t = 1 s.
#
# Base point (preset "vsm_coupled", campaigns/presets.py; pu of the device base). The sampled
# (and tied) entries are replaced by the draws, the others are documented choices kept fixed:
#   M = [[0, 0], [0, 10]]      M22 = 2H with H = 5 s; M11 = M12 = M21 = 0
#   D = [[1, 0.1], [0.1, 20]]  D12 = 0.1 (sampled), D21 = D12 (tied); D11 = 1; D22 = 20
#                              (5 % frequency droop)
#   K = [[20, 0], [0, 0]]      K11 = 20 (5 % voltage droop); K22 = 0; K12 = K21 = 0
#   dual = false
name: vsm_coupled
grid:
  case: wscc9
  replace_generators: true
gsc:
  preset: vsm_coupled
parameters:
  - {name: D12, distribution: log_uniform, low: 0.01, high: 100}
ties:
  D21: D12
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
