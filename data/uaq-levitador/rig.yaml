maglev_gym_preset: 1
name: uaq-levitador
source: 'python -m maglev_gym.calibrate: hyperbolic law fitted to 3 log(s) (dataset_constante_20251217_205611,
  dataset_escalon_20251217_205858, dataset_senoidal_20251217_205952)'
plant:
  m: 0.018
  R: 3.7334121378665053
  E: 4.6160013328844585
  u_offset: -1.7125085797917599
  u_knee: 0.8043794409823748
  b: 0.0
  g: 9.81
  z_max: 0.02087
  z_nominal: 0.004888
  unipolar: true
  law: hyperbolic
  magnetics: {L1: 0.04259586222060934, L0: 0.036987708974331776, a: 0.0052}
env:
  control_period: 0.01
  reference:
    range: [0.004, 0.006]
  sensor: {noise_v: 0.010146088188418442, current_noise: 0.018958647136524318}
drive:
  gain: 0.46815429339598974
  offset: -1.7125085797917599
  command_range: [0.0, 9.86]
  delay_samples: 0
  sample_time: 0.01
  knee: 0.8043794409823748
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
    L0: {value: 0.036987708974331776, unit: H, status: fitted, low: 0.030792873365936307, high: 0.043182544582727245,
      std: 0.0031606884908393935, note: '95 % range [0.03079, 0.04318] from the recordings'' disagreement
        (the 3 fits with one recording left out give 0.03523 to 0.04023 H)'}
    a: {value: 0.0052, unit: m, status: fixed}
    L1: {value: 0.04259586222060934, unit: H, status: fitted, low: 0.030960064174099196, high: 0.05809198268162015,
      std: 0.005936740745387077}
    R: {value: 3.7334121378665053, unit: ohm, status: fitted, low: 3.0475693124360363, high: 4.712407592060393,
      std: 0.34992623886985147}
    gain: {value: 0.46815429339598974, unit: V per command unit, status: fitted, low: 0.3792890383470515,
      high: 0.5912582471749698, std: 0.045340248979009824}
    offset: {value: -1.7125085797917599, unit: V, status: fitted, low: -2.165003204054409, high: -1.3631627155978503,
      std: 0.17824096103270534}
    knee: {value: 0.8043794409823748, unit: V, status: fitted, low: 0.6409787105316572, high: 1.0176046666692287,
      std: 0.08336925154727419}
    delay_samples: {value: 0.0, unit: samples, status: chosen, note: 'the lowest cost (cost by option
        0: 0.0009977, 1: 0.01167; 95 % threshold 7.87e-06)'}
    unipolar: {value: 1.0, unit: '', status: not fitted, note: 'the knee map''s volts are > 0, so the
        current it drives never reverses: the clamp is set and never acts'}
    sensor_gain: {value: 1.0, unit: '', status: not fitted, note: 'no reference sensor (true_gap) in the
        logs: the gap sensor''s gain and offset are not identifiable'}
    sensor_offset: {value: 0.0, unit: m, status: not fitted, note: 'no reference sensor (true_gap) in
        the logs: the gap sensor''s gain and offset are not identifiable'}
  errors:
    dataset_constante_20251217_205611: {nrmse: 0.05850373719482213, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.077851081881604, held_bias: -0.077851081881604,
      held_sim_median_error: 0.0065838425155472224, held_sim_bias: 0.0062035872217566235}
    dataset_escalon_20251217_205858: {nrmse: 0.05838184475539707, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.036962706033979886, held_bias: 0.0331064538530611,
      held_sim_median_error: 0.0056430185149860534, held_sim_bias: -0.0023843120328163048}
    dataset_senoidal_20251217_205952: {nrmse: 0.06581037469806368, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.07576638908438721, held_bias: 0.024081226800109712,
      held_sim_median_error: 0.007046088517868365, held_sim_bias: -0.0013214022112214008}
  notes: ['m: fixed by the user (it sets the force''s scale: the held current alone gives L0 a / m).',
    'b (viscous friction): not fitted, 0: the ball''s motion is imposed from the log, the fit sees no
      friction.', 'electrical fit''s least-constrained direction (relative changes): +0.56 L1, +0.41 R,
      +0.41 gain, +0.42 offset, +0.42 knee.', 'unipolar: the knee map''s volts are > 0, so the current
      it drives never reverses: the clamp is set and never acts.', 'sensor_gain, sensor_offset: no reference
      sensor (true_gap) in the logs: the gap sensor''s gain and offset are not identifiable.', 'a fixed
      by the user; with it free the logs give L0 in [1e-12, 0.1312] H; a in [1e-12, 0.004297] m: not identifiable
      (L0, a).', 'the travel z_max = 0.02087 m is the largest logged gap (no --travel): the env''s end
      of travel and its stops are there; --travel gives the rig''s.', 'the commands of duty 0 and 1 are
      the logged extremes 0 and 9.86 (no --command-range): the env''s duty spans what was logged; --command-range
      gives the drive''s.']
  cross_validation:
    dataset_constante_20251217_205611: {nrmse: 0.06041464579015442, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.11577780256508968, held_bias: -0.11577780256508968,
      held_sim_median_error: 0.008124768108058067, held_sim_bias: 0.007982903559188403}
    dataset_escalon_20251217_205858: {nrmse: 0.06698806740527516, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.05086611044944578, held_bias: 0.050091364598789045,
      held_sim_median_error: 0.009137618104230638, held_sim_bias: -0.008446150995798873}
    dataset_senoidal_20251217_205952: {nrmse: 0.06650875577871226, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.07764211224847267, held_bias: 0.04936375526300851,
      held_sim_median_error: 0.0068908622085640525, held_sim_bias: -0.0011646452886861502}
  command: python -m maglev_gym.calibrate data/uaq-levitador/dataset_constante_20251217_205611.txt.gz
    data/uaq-levitador/dataset_escalon_20251217_205858.txt.gz data/uaq-levitador/dataset_senoidal_20251217_205952.txt.gz
    --columns t=t,gap=y,current=i,command=u,reference=yd --encoding latin-1 --law hyperbolic --mass 0.018
    --fix a=0.0052 --name uaq-levitador --out rig.yaml --report calibration-report
