maglev_gym_preset: 1
name: uaq-levitador
source: 'python -m maglev_gym.calibrate: hyperbolic law fitted to 3 log(s) (dataset_constante_20251217_205611,
  dataset_escalon_20251217_205858, dataset_senoidal_20251217_205952)'
plant:
  m: 0.018
  R: 3.927093388851613
  E: 4.855469385199106
  u_offset: -1.8013497823743185
  u_knee: 0.8461088890569757
  b: 0.0
  g: 9.81
  z_max: 0.02087
  z_nominal: 0.004888
  unipolar: true
  law: hyperbolic
  magnetics: {L1: 0.044805639962030464, L0: 0.03890655560184544, a: 0.0052}
env:
  control_period: 0.01
  reference:
    range: [0.004, 0.006]
  sensor: {noise_v: 0.010146088188418442, current_noise: 0.018958647136524318}
drive:
  gain: 0.49244111411755637
  offset: -1.8013497823743185
  command_range: [0.0, 9.86]
  delay_samples: 0
  sample_time: 0.01
  knee: 0.8461088890569757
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
    L0: {value: 0.03890655560184544, unit: H, status: fitted, low: 0.035389196787711706, high: 0.04242391441597917,
      std: 0.0017946037998035707}
    a: {value: 0.0052, unit: m, status: fixed}
    L1: {value: 0.044805639962030464, unit: H, status: fitted, low: 0.03389836405942408, high: 0.06253032788698437,
      std: 0.003609048238540758}
    R: {value: 3.927093388851613, unit: ohm, status: fitted, low: 3.2397612597862375, high: 5.046974437603956,
      std: 0.2182012714542853}
    gain: {value: 0.49244111411755637, unit: V per command unit, status: fitted, low: 0.40599659829189955,
      high: 0.6332599282781695, std: 0.028271151454793367}
    offset: {value: -1.8013497823743185, unit: V, status: fitted, low: -2.3189577972875894, high: -1.483572434302241,
      std: 0.11382054974065138}
    knee: {value: 0.8461088890569757, unit: V, status: fitted, low: 0.6964308536044262, high: 1.0900208148834822,
      std: 0.053981320903988}
    delay_samples: {value: 0.0, unit: samples, status: chosen, note: 'the lowest cost (cost by option
        0: 0.0009977, 1: 0.01167; 95 % threshold 8.99e-06)'}
    unipolar: {value: 1.0, unit: '', status: not fitted, note: 'the knee map''s volts are > 0, so the
        current it drives never reverses: the clamp is set and never acts'}
    sensor_gain: {value: 1.0, unit: '', status: not fitted, note: 'no reference sensor (true_gap) in the
        logs: the gap sensor''s gain and offset are not identifiable'}
    sensor_offset: {value: 0.0, unit: m, status: not fitted, note: 'no reference sensor (true_gap) in
        the logs: the gap sensor''s gain and offset are not identifiable'}
  errors:
    dataset_constante_20251217_205611: {nrmse: 0.05850373671310585, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.10087849573391611, held_bias: -0.10087849573391611,
      held_sim_median_error: 0.006583842327324674, held_sim_bias: 0.006203587104528507}
    dataset_escalon_20251217_205858: {nrmse: 0.05838184464926629, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.029207576391129197, held_bias: 0.007308267248980704,
      held_sim_median_error: 0.005643018625186014, held_sim_bias: -0.002384312270289013}
    dataset_senoidal_20251217_205952: {nrmse: 0.0658103749724795, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.07500526838890381, held_bias: -0.0014915866192540261,
      held_sim_median_error: 0.007046088435997633, held_sim_bias: -0.0013214020634981227}
  notes: ['m: fixed by the user (it sets the force''s scale: the held current alone gives L0 a / m).',
    'b (viscous friction): not fitted, 0: the ball''s motion is imposed from the log, the fit sees no
      friction.', 'electrical fit''s least-constrained direction (relative changes): +0.56 L1, +0.41 R,
      +0.41 gain, +0.42 offset, +0.42 knee.', 'unipolar: the knee map''s volts are > 0, so the current
      it drives never reverses: the clamp is set and never acts.', 'sensor_gain, sensor_offset: no reference
      sensor (true_gap) in the logs: the gap sensor''s gain and offset are not identifiable.', 'a fixed
      by the user; with it free the logs give L0 in [0.03653, 0.06945] H; a in [0.0007102, 0.003845] m:
      not identifiable (a).', 'the travel z_max = 0.02087 m is the largest logged gap (no --travel): the
      env''s end of travel and its stops are there; --travel gives the rig''s.', 'the commands of duty
      0 and 1 are the logged extremes 0 and 9.86 (no --command-range): the env''s duty spans what was
      logged; --command-range gives the drive''s.']
  cross_validation:
    dataset_constante_20251217_205611: {nrmse: 0.06041464549041956, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.13674187264926935, held_bias: -0.13674187264926935,
      held_sim_median_error: 0.00812476807136242, held_sim_bias: 0.007982903632065552}
    dataset_escalon_20251217_205858: {nrmse: 0.06698806767673177, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.030106791800689425, held_bias: 0.013534917561446869,
      held_sim_median_error: 0.009137618304861428, held_sim_bias: -0.008446150985422396}
    dataset_senoidal_20251217_205952: {nrmse: 0.0665087539302184, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.07537890240758749, held_bias: 0.03837642861696433,
      held_sim_median_error: 0.006890863299600758, held_sim_bias: -0.0011646441283622022}
  command: python -m maglev_gym.calibrate data/uaq-levitador/dataset_constante_20251217_205611.txt.gz
    data/uaq-levitador/dataset_escalon_20251217_205858.txt.gz data/uaq-levitador/dataset_senoidal_20251217_205952.txt.gz
    --columns t=t,gap=y,current=i,command=u,reference=yd --encoding latin-1 --law hyperbolic --mass 0.018
    --fix a=0.0052 --name uaq-levitador --out rig.yaml --report calibration-report
