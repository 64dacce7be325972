# Defaults of the three nodes of the graph (section 3 of the paper, lockstep at 1 kHz).
# Load with: --ros-args --params-file config/params.yaml
# For realtime set time_mode: realtime and use_sim_time: false on all three nodes.
plant:
  ros__parameters:
    use_sim_time: true
    time_mode: lockstep          # lockstep | realtime
    gravity_form: printed        # printed (eq 74 as printed) | physical
    plant_factor: 1.2            # eq 76: true masses/inertias = 1.2 x nominal
    disturbance:
      enabled: true              # eq 77
      scale: 1.0
    integration_step: 0.0001     # RK4 step [s]; must divide control_period
    control_period: 0.001        # h [s]
    clock_period: 0.001          # lockstep: /clock every this many simulated s (multiple of h)
    effort_limit: 50.0           # actuator clip [N m]
    joint_names: [joint1, joint2]
    initial_q: [1.0, 1.5]        # [rad]
    initial_dq: [0.0, -2.0]      # [rad/s]
    duration: 0.0                # [s], 0 = forever
    exit_on_done: true
    wait_for_start: false        # true: step 0 only after a /plant/start (std_srvs/Trigger) call
    command_timeout: 0.05        # realtime: zero torque when the held command is older [s]
    resend_timeout: 0.5          # lockstep: re-send an unanswered sample after [wall s]
    realtime_priority: 50        # realtime: SCHED_FIFO priority of every thread of the process (0: off)
    diagnostics_period: 1.0      # realtime: loop health on /diagnostics every [wall s]

trajectory:
  ros__parameters:
    use_sim_time: true
    time_mode: lockstep
    profile: paper               # paper | hold | sinusoid | point_to_point
    hold:
      q: [1.25, 1.25]
    sinusoid:
      offset: [1.0, 1.0]
      amplitude: [0.5, 0.5]
      frequency: [0.25, 0.25]
      phase: [0.0, 0.0]
    point_to_point:
      start: [1.0, 1.5]
      goal: [0.5, 2.0]
      t_start: 0.0
      duration: 2.0
    control_period: 0.001
    preview_points: 200
    lockstep_nice: 10            # lockstep: this process niced (off the loop's critical path)
    joint_names: [joint1, joint2]

controller:
  ros__parameters:
    use_sim_time: true
    time_mode: lockstep
    mode: rtvsmc                 # rtvsmc | atvsmc | anftsmc | aitsmc | ctpd
    gravity_form: printed
    joint_names: [joint1, joint2]
    state_timeout: 0.02          # realtime staleness [s]
    realtime_priority: 50        # realtime: SCHED_FIFO priority of every thread of the process (0: off)
    reference_timeout: 1.0       # realtime staleness [s]
    tf: 1.0
    n: 5.0
    p: 5.0
    delta: 0.01
    K: [120.0]
    eta: 0.5
    d_bounds: [9.5, 2.2, 2.8]
    lambda_gains: [0.01, 0.01, 0.01]
    d_hat_init: [0.0, 0.0, 0.0]
    d_hat_max: .inf
    adapt_dt_max: 0.05
    switching: fsat
    epsilon: 0.1
    rho: 0.7
    saturation: smooth
    tau_max: 50.0
    inverse_norm: spectral
    # Baseline laws (section 3.3): their options live under the mode name.
    anftsmc:
      alpha: 2.0
      beta: 1.6666666666666667
      k1: [1.0]
      k2: [1.0]
      k: [250.0]
      eta: 0.5
      lambda_gains: [0.01, 0.01, 0.01]
      b_hat_init: [0.0, 0.0, 0.0]
      b_hat_max: .inf
      adapt_dt_max: 0.05
      switching: sign
      epsilon: 0.1
      rho: 0.7
      saturation: "none"
      tau_max: 50.0
    aitsmc:
      exponent_pair: swapped
      k1: [3.0]
      k2: [1.0]
      k: [100.0]
      gamma: [100.0]
      a_hat_init: [0.0]
      a_hat_max: .inf
      mu: 0.001
      a_hat_dead_zone: 0.0
      unit_vector: boundary_layer
      boundary_epsilon: 0.2
      psi_error: e2
      feedback_sign: minus
      integral_init: zero
      adapt_dt_max: 0.05
      saturation: "none"
      tau_max: 50.0
    ctpd:
      Kp: [100.0]
      Kd: [20.0]
      saturation: clip
      tau_max: 50.0
