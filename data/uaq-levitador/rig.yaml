maglev_gym_preset: 1
name: uaq-levitador
source: 'python -m maglev_gym.calibrate: hyperbolic law fitted to 3 log(s) (dataset_constante_20251217_205611,
  dataset_escalon_20251217_205858, dataset_senoidal_20251217_205952)'
plant:
  m: 0.018
  R: 3.90832149520475
  E: 4.833489860048132
  u_offset: -1.793834408414337
  u_knee: 0.8426301364129422
  b: 0.0
  g: 9.81
  z_max: 0.02087
  z_nominal: 0.004888
  unipolar: true
  law: hyperbolic
  magnetics: {L1: 0.04426204079799403, L0: 0.03895527228559382, a: 0.0052}
env:
  control_period: 0.01
  reference:
    range: [0.004, 0.006]
  sensor: {noise_v: 0.018338314114699047, current_noise: 0.018958647136524318}
drive:
  gain: 0.49021195335173756
  offset: -1.793834408414337
  command_range: [0.0, 9.86]
  delay_samples: 0
  sample_time: 0.01
  knee: 0.8426301364129422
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
    L1: {value: 0.04426204079799403, unit: H, status: fitted, low: 0.03447131203381622, high: 0.05683358537909409,
      std: 0.0033852349419914783}
    R: {value: 3.90832149520475, unit: ohm, status: fitted, low: 3.2912220020062963, high: 4.702313969312775,
      std: 0.20543146157351763}
    gain: {value: 0.49021195335173756, unit: V per command unit, status: fitted, low: 0.41258655323724497,
      high: 0.590074496401429, std: 0.02666964851979909}
    offset: {value: -1.793834408414337, unit: V, status: fitted, low: -2.1610137523526403, high: -1.5083934585273844,
      std: 0.10810456552974916}
    knee: {value: 0.8426301364129422, unit: V, status: fitted, low: 0.7081645346516663, high: 1.0156579713329352,
      std: 0.05117219707435789}
    delay_samples: {value: 0.0, unit: samples, status: chosen, note: 'the lowest cost (cost by option
        0: 0.001004, 1: 0.01175; 95 % threshold 8.96e-06)'}
    unipolar: {value: 1.0, unit: '', status: not fitted, note: 'the knee map''s volts are > 0, so the
        current it drives never reverses: the clamp is set and never acts'}
    sensor_gain: {value: 1.0, unit: '', status: not fitted, note: 'no reference sensor (true_gap) in the
        logs: the gap sensor''s gain and offset are not identifiable'}
    sensor_offset: {value: 0.0, unit: m, status: not fitted, note: 'no reference sensor (true_gap) in
        the logs: the gap sensor''s gain and offset are not identifiable'}
  errors:
    dataset_constante_20251217_205611: {nrmse: 0.05881924285937059, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.10119484493266517, held_bias: -0.10119484493266517,
      held_sim_median_error: 0.006583010977346648, held_sim_bias: 0.006168849910528351}
    dataset_escalon_20251217_205858: {nrmse: 0.058831882740651875, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.03180192084895572, held_bias: 0.006652845701325738,
      held_sim_median_error: 0.005687682165365082, held_sim_bias: -0.002362218052848475}
    dataset_senoidal_20251217_205952: {nrmse: 0.06615470716980774, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.075968521035786, held_bias: -0.002761758632100486,
      held_sim_median_error: 0.00707428812202876, held_sim_bias: -0.0013369159065224623}
  notes: ['m: fixed by the user (it sets the force''s scale: the held current alone gives L0 a / m).',
    'b (viscous friction): not fitted, 0: the ball''s motion is imposed from the log, the fit sees no
      friction.', 'electrical fit''s least-constrained direction (relative changes): +0.56 L1, +0.41 R,
      +0.41 gain, +0.42 offset, +0.42 knee.', 'unipolar: the knee map''s volts are > 0, so the current
      it drives never reverses: the clamp is set and never acts.', 'sensor_gain, sensor_offset: no reference
      sensor (true_gap) in the logs: the gap sensor''s gain and offset are not identifiable.', 'a fixed
      by the user; with it free the logs give L0 in [0.03656, 0.06686] H; a in [0.0006966, 0.003424] m:
      not identifiable (a).']
  cross_validation:
    dataset_constante_20251217_205611: {nrmse: 0.060696590792976825, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.1370387388835831, held_bias: -0.1370387388835831,
      held_sim_median_error: 0.008131690639409106, held_sim_bias: 0.007996711858717087}
    dataset_escalon_20251217_205858: {nrmse: 0.06732661250194123, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.03266576107446062, held_bias: 0.012841339511293404,
      held_sim_median_error: 0.009238313891877015, held_sim_bias: -0.008494982822434605}
    dataset_senoidal_20251217_205952: {nrmse: 0.06674372498354099, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.07954403679652133, held_bias: 0.037081933711383686,
      held_sim_median_error: 0.006934367441527645, held_sim_bias: -0.001243038369173055}
  command: python -m maglev_gym.calibrate data/uaq-levitador/dataset_constante_20251217_205611.txt.gz
    data/uaq-levitador/dataset_escalon_20251217_205858.txt.gz data/uaq-levitador/dataset_senoidal_20251217_205952.txt.gz
    --columns t=t,gap=y,current=i,command=u,reference=yd --encoding latin-1 --law hyperbolic --mass 0.018
    --fix a=0.0052 --name uaq-levitador --out data/uaq-levitador/rig.yaml --report /tmp/rigl1/uaq-report
