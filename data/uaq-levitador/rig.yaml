maglev_gym_preset: 1
name: uaq-levitador
source: 'python -m maglev_gym.calibrate: hyperbolic law fitted to 3 log(s) (dataset_constante_20251217_205611,
  dataset_escalon_20251217_205858, dataset_senoidal_20251217_205952)'
plant:
  m: 0.018
  R: 5.543886527443197
  E: 6.866328997603962
  u_offset: -2.5542812208183205
  u_knee: 1.2010927276572123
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
  gain: 0.6963822512782923
  offset: -2.5542812208183205
  command_range: [0.0, 9.86]
  delay_samples: 0
  sample_time: 0.01
  knee: 1.2010927276572123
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
    R: {value: 5.543886527443197, unit: ohm, status: fitted, low: 5.428414365662431, high: 5.659358689223963,
      std: 0.05891545084072742}
    gain: {value: 0.6963822512782923, unit: V per command unit, status: fitted, low: 0.6735950070248344,
      high: 0.7191694955317502, std: 0.011626358664343209}
    offset: {value: -2.5542812208183205, unit: V, status: fitted, low: -2.7116884839501982, high: -2.396873957686443,
      std: 0.08031130386756385}
    knee: {value: 1.2010927276572123, unit: V, status: fitted, low: 1.1178843019550033, high: 1.2843011533594213,
      std: 0.042454058522782286}
    L1: {value: 0.0704, unit: H, status: fixed}
    delay_samples: {value: 0.0, unit: samples, status: chosen, note: 'the lowest cost (cost by option
        0: 0.001014, 1: 0.01298, 2: 0.01037; 95 % threshold 9.05e-06)'}
    unipolar: {value: 1.0, unit: '', status: not fitted, note: 'the knee map''s volts are > 0, so the
        current it drives never reverses: the clamp is set and never acts'}
    sensor_gain: {value: 1.0, unit: '', status: not fitted, note: 'no reference sensor (true_gap) in the
        logs: the gap sensor''s gain and offset are not identifiable'}
    sensor_offset: {value: 0.0, unit: m, status: not fitted, note: 'no reference sensor (true_gap) in
        the logs: the gap sensor''s gain and offset are not identifiable'}
  errors:
    dataset_constante_20251217_205611: {nrmse: 0.060258650858914395, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.10119484493266517, held_bias: -0.10119484493266517,
      held_sim_median_error: 0.006610620552070401, held_sim_bias: 0.006091273587500501}
    dataset_escalon_20251217_205858: {nrmse: 0.059310296387064185, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.03180192084895572, held_bias: 0.006652845701325738,
      held_sim_median_error: 0.0057400581025608965, held_sim_bias: -0.002421172033722163}
    dataset_senoidal_20251217_205952: {nrmse: 0.06624949432617162, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.075968521035786, held_bias: -0.002761758632100486,
      held_sim_median_error: 0.007192642793828918, held_sim_bias: -0.0013078175538183134}
  notes: ['m: fixed by the user (it sets the force''s scale: the held current alone gives L0 a / m).',
    'b (viscous friction): not fitted, 0: the ball''s motion is imposed from the log, the fit sees no
      friction.', 'electrical fit''s least-constrained direction (relative changes): +0.21 R, +0.35 gain,
      +0.58 offset, +0.71 knee.', 'unipolar: the knee map''s volts are > 0, so the current it drives never
      reverses: the clamp is set and never acts.', 'sensor_gain, sensor_offset: no reference sensor (true_gap)
      in the logs: the gap sensor''s gain and offset are not identifiable.', 'L1 fixed by the user; with
      it free the logs give L1 in [0.03447, 0.05683] H; R in [3.291, 4.702] ohm; gain in [0.4126, 0.5901]
      V per command unit; offset in [-2.161, -1.508] V; knee in [0.7082, 1.016] V: all identified: fixing
      it was not needed.', 'a fixed by the user; with it free the logs give L0 in [0.03656, 0.06686] H;
      a in [0.0006966, 0.003424] m: not identifiable (a).']
  cross_validation:
    dataset_constante_20251217_205611: {nrmse: 0.061737011281078065, persistence_nrmse: 0.32265718061418003,
      quasi_steady_samples: 2334.0, held_median_error: 0.1370387388835831, held_bias: -0.1370387388835831,
      held_sim_median_error: 0.007984486966953086, held_sim_bias: 0.00788707940342992}
    dataset_escalon_20251217_205858: {nrmse: 0.0674837272869507, persistence_nrmse: 0.38540809203149684,
      quasi_steady_samples: 2558.0, held_median_error: 0.03266576107446062, held_bias: 0.012841339511293404,
      held_sim_median_error: 0.009259520857745784, held_sim_bias: -0.008587820101131072}
    dataset_senoidal_20251217_205952: {nrmse: 0.06709515062971458, persistence_nrmse: 0.19984814486777727,
      quasi_steady_samples: 1112.0, held_median_error: 0.07954403679652133, held_bias: 0.037081933711383686,
      held_sim_median_error: 0.00723196562499151, held_sim_bias: -0.0011824266091815527}
  command: python -m maglev_gym.calibrate data/uaq-levitador/dataset_constante_20251217_205611.txt.gz
    data/uaq-levitador/dataset_escalon_20251217_205858.txt.gz data/uaq-levitador/dataset_senoidal_20251217_205952.txt.gz
    --columns t=t,gap=y,current=i,command=u,reference=yd --encoding latin-1 --law hyperbolic --mass 0.018
    --fix L1=0.0704,a=0.0052 --name uaq-levitador --out data/uaq-levitador/rig.yaml --report /tmp/drv/uaq-report
