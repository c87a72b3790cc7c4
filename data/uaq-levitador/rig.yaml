maglev_gym_preset: 1
name: uaq-levitador
source: 'python -m maglev_gym.calibrate: hyperbolic law fitted to 3 log(s) (dataset_constante_20251217_205611,
  dataset_escalon_20251217_205858, dataset_senoidal_20251217_205952)'
plant:
  m: 0.018
  R: 5.366907595956574
  E: 5.7096460949351835
  u_offset: -1.6307208813591865
  b: 0.0
  g: 9.81
  z_max: 0.02087
  z_nominal: 0.004888
  unipolar: true
  law: hyperbolic
  magnetics: {L1: 0.0704, L0: 0.03895527228559382, a: 0.0052}
env:
  control_period: 0.01
  reference:
    range: [0.004, 0.006]
  sensor: {noise_v: 0.018338314114699047, current_noise: 0.018958647136524318}
drive:
  gain: 0.5790716120623919
  offset: -1.6307208813591865
  command_range: [0.0, 9.86]
  delay_samples: 0
  sample_time: 0.01
sensor:
  gap:
    gain: {value: 1.0, status: not fitted, note: 'no reference sensor (true_gap) in the logs: the gap
        sensor''s gain and offset are not identifiable'}
    offset: {value: 0.0, unit: m, status: not fitted, note: 'no reference sensor (true_gap) in the logs:
        the gap sensor''s gain and offset are not identifiable'}
    quantum: 4.799999999999943e-05
    noise_std: 1.3264311072954068e-05
    range: [0.0, 0.02087]
  current: {quantum: 0.0021999999999999797, noise_std: 0.018958647136524318}
fit:
  law: hyperbolic
  logs: [dataset_constante_20251217_205611, dataset_escalon_20251217_205858, dataset_senoidal_20251217_205952]
  parameters:
    m: {value: 0.018, unit: kg, status: fixed}
    L0: {value: 0.03895527228559382, unit: H, status: fitted, low: 0.03543164848243176, high: 0.04247889608875588,
      std: 0.0017978002815133124}
    a: {value: 0.0052, unit: m, status: fixed}
    R: {value: 5.366907595956574, unit: ohm, status: fitted, low: 4.981059129864224, high: 5.7469789664070134,
      std: 0.05750261554706656}
    gain: {value: 0.5790716120623919, unit: V per command unit, status: fitted, low: 0.5307102151434347,
      high: 0.6270606364053872, std: 0.004012890176563319}
    offset: {value: -1.6307208813591865, unit: V, status: fitted, low: -1.7937929694951051, high: -1.4676487932232678,
      std: 0.029765814382051562}
    L1: {value: 0.0704, unit: H, status: fixed}
    delay_samples: {value: 0.0, unit: samples, status: chosen, note: 'the lowest cost (cost by option
        0: 0.003346, 1: 0.01482, 2: 0.01248; 95 % threshold 0.000202)'}
    unipolar: {value: 1.0, unit: '', status: chosen, note: 'the lowest cost (cost by option False: 0.009835,
        True: 0.003346; 95 % threshold 0.000202)'}
    sensor_gain: {value: 1.0, unit: '', status: not fitted, note: 'no reference sensor (true_gap) in the
        logs: the gap sensor''s gain and offset are not identifiable'}
    sensor_offset: {value: 0.0, unit: m, status: not fitted, note: 'no reference sensor (true_gap) in
        the logs: the gap sensor''s gain and offset are not identifiable'}
  errors:
    dataset_constante_20251217_205611: {nrmse: 0.11413866543130816, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.10119484493266517, held_bias: -0.10119484493266517}
    dataset_escalon_20251217_205858: {nrmse: 0.09123753040269772, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.03180192084895572, held_bias: 0.006652845701325738}
    dataset_senoidal_20251217_205952: {nrmse: 0.13602321861793829, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.075968521035786, held_bias: -0.002761758632100486}
  notes: ['m: fixed by the user (it sets the force''s scale: the held current alone gives L0 a / m).',
    'b (viscous friction): not fitted, 0: the ball''s motion is imposed from the log, the fit sees no
      friction.', 'electrical fit''s least-constrained direction (relative changes): -0.57 R, -0.58 gain,
      -0.59 offset.', 'sensor_gain, sensor_offset: no reference sensor (true_gap) in the logs: the gap
      sensor''s gain and offset are not identifiable.', 'L1 fixed by the user; with it free the logs give
      L1 in [0.0156, 0.3133] H; R in [2.034, 20.28] ohm; gain in [0.2192, 2.187] V per command unit; offset
      in [-6.156, -0.6167] V: not identifiable (L1, R, gain, offset).', 'a fixed by the user; with it
      free the logs give L0 in [0.03656, 0.06686] H; a in [0.0006966, 0.003424] m: not identifiable (a).']
  cross_validation:
    dataset_constante_20251217_205611: {nrmse: 0.11717410914351309, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.1370387388835831, held_bias: -0.1370387388835831}
    dataset_escalon_20251217_205858: {nrmse: 0.10663686118787613, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.03266576107446062, held_bias: 0.012841339511293404}
    dataset_senoidal_20251217_205952: {nrmse: 0.13741756233084151, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.07954403679652133, held_bias: 0.037081933711383686}
  command: python -m maglev_gym.calibrate data/uaq-levitador/dataset_constante_20251217_205611.txt.gz
    data/uaq-levitador/dataset_escalon_20251217_205858.txt.gz data/uaq-levitador/dataset_senoidal_20251217_205952.txt.gz
    --columns t=t,gap=y,current=i,command=u,reference=yd --encoding latin-1 --law hyperbolic --mass 0.018
    --fix L1=0.0704,a=0.0052 --name uaq-levitador --out data/uaq-levitador/rig.yaml --report /tmp/a23/uaq-report
