# Model parameters of the seed paper ("Bifurcation and chaos analysis of a gear-shaft-bearing system
# considering tooth-bearing backlash nonlinearity and time-varying mesh stiffness"), in SI units.
# Every key is declared (type, range, unit, meaning) once, in gearbox_sim_node/model/config.py;
# this file only holds the values. Override any of them with a dotted key: mesh.half_backlash=4e-6.
# Where the paper leaves a value open, the choice is taken here and commented; docs/model.md gives the reasons.

model:
  case: coupled                 # tooth_only | uncoupled | coupled (paper section 3.2)
  fidelity: fe                  # fe (finite-element gear-shaft-bearing) | lumped (1-DOF transmission-error model)

gears:                          # paper Table 1
  pinion_teeth: 23              # driving gear
  wheel_teeth: 57
  normal_module: 3.85e-3
  normal_pressure_angle_deg: 25.0
  helix_angle_deg: 15.0
  face_width: 0.035
  addendum_coefficient: 1.0     # not given: standard basic rack (ISO 53), no profile shift
  dedendum_coefficient: 1.25    # not given: standard basic rack
  density: 7850.0               # gear bodies are rigid solid steel disks of pitch radius and face width...
  pinion_mass: null             # ...unless a value is given here (kg)
  pinion_polar_inertia: null    # kg m^2, about the shaft axis
  pinion_diametral_inertia: null  # kg m^2, about a diameter
  wheel_mass: null
  wheel_polar_inertia: null
  wheel_diametral_inertia: null
  drive_direction: 1            # +1: pinion torque about +z, drive flank = upper signs of Eq. 3; -1: reverse flank
  position_angle_deg: 0.0       # phi_0 of Eq. 2: direction of the wheel centre seen from the pinion centre

mesh:                           # paper section 3.1
  stiffness_mean: 6.0e8         # N/m
  stiffness_amplitude: 6.0e7    # N/m, (max - min)/2 of the waveform
  stiffness_waveform: helical   # harmonic | rectangular | helical (contact-line length, Cai-type)
  stiffness_scale: 1.0          # s of section 4.3: K_m = s K_m(t)
  damping_ratio: 0.025          # not given: c_m = 2 xi sqrt(k_m m_e); calibrated (see load.input_torque)
  half_backlash: 6.0e-6         # b0; the paper's "12 um" tooth backlash is 2 b0
  te_amplitude: 14.1e-6         # e_m of Eq. 5
  te_phase: 2.356194490192345   # phi_1 of Eq. 5, rad: not given; 135 deg, calibrated (see load.input_torque)

shafts:                         # paper Table 2, two identical shafts
  length: 0.1
  outer_diameter: 0.05
  inner_diameter: 0.04
  young_modulus: 2.09e11
  density: 7850.0
  poisson_ratio: 0.3            # the paper prints 0.03, a typo for steel
  elements: 20                  # per shaft: "40 shaft units" in all; gear at mid-span, bearings at both ends
  rayleigh_damping_ratio: 0.02811  # not given: alpha, beta for this ratio at the first two flexible modes;
                                # calibrated (see load.input_torque)

bearings:                       # paper Table 3, four identical bearings
  radial_stiffness: 5.0e7       # k_xx = k_yy, N/m
  axial_stiffness: 1.0e7        # k_zz, N/m
  tilt_stiffness: 5.0e5         # k_theta_x = k_theta_y (the paper's "torsional"; unit printed as N/m, taken as N m/rad)
  damping: 1000.0               # N s/m on x, y, z (acts while in contact)
  radial_clearance: 6.0e-6      # b1 of Eq. 21
  axial_clearance: 6.0e-6       # b2 of Eq. 21
  radial_stiffness_scale: 1.0   # r of section 4.4 on k_xx, k_yy
  axial_stiffness_scale: 1.0    # r of section 4.4 on k_zz

load:
  input_torque: 1.392           # not given: N m on the pinion; the wheel carries the matching load torque.
                                # Calibrated with mesh.damping_ratio, shafts.rayleigh_damping_ratio and
                                # mesh.te_phase by gearbox-sim calibrate (docs/paper_calibration.md): the best of
                                # 248 pre-screened and 6 fully studied points, 15 of the paper's 24 claims agreed
                                # (2 of them borderline). The former defaults: xi 0.055 at phase 0 (13 of 24),
                                # msg_configs/paper_10Nm.yaml (10.15 N m, 11 of 24) and
                                # msg_configs/paper_100Nm.yaml (100 N m, 9 of 24).
  speed_rpm: 4000.0             # pinion speed of a single run
  max_speed_rpm: 10000.0        # commands above this are refused

solver:
  sample_rate_hz: 20000.0       # output samples per second of simulated time
  substeps: 4                   # integration steps per output sample (step = 1/(sample_rate*substeps) = 12.5 us):
                                # the coarsest step whose Poincare error stays under 0.3 % of the DTE p-p from
                                # 1000 to 8000 r/min at this calibrated point (at most 0.25 %; 3 substeps: 0.44 %)
                                # and whose sweeps classify as a 4x finer step's on 95 % of the steps (docs/solver.md)
  modal_cutoff_hz: 15000.0      # keep the linear modes below this frequency (the two at 16-17 kHz move no
                                # figure of the bench: docs/solver.md)...
  implicit_bearings: false      # a separated mesh runs implicitly, a bearing in its clearance explicitly (faster
                                # and more accurate at this step; the paper's studies at 3.1 us set it true)
  static_correction: true       # ...plus the truncated modes' static share (12 Ritz vectors, docs/solver.md)
  max_displacement: 1.0e-3      # m; any nonlinear DOF beyond this is reported as a numerical blow-up

faults:                         # all healthy; a condition-monitoring run sets some (docs/model.md: Faults)
  pinion_crack_tooth: 0
  pinion_crack_severity: 0.0
  pinion_spall_tooth: 0
  pinion_spall_width: 0.0
  pinion_spall_depth: 0.0
  wheel_crack_tooth: 0
  wheel_crack_severity: 0.0
  wheel_spall_tooth: 0
  wheel_spall_width: 0.0
  wheel_spall_depth: 0.0
  pinion_eccentricity: 0.0
  wheel_eccentricity: 0.0
  pinion_drive_end_wear: 0.0
  pinion_free_end_wear: 0.0
  wheel_drive_end_wear: 0.0
  wheel_free_end_wear: 0.0

sensors:                        # what a condition-monitoring DAQ records (docs/sensors.md gives the sources)
  enabled: false                # off: the other channels as before, at no cost; on: topic gearbox/sensors
  daq_rate_hz: 25600.0          # a standard DAQ rate (20000, 25600 and 51200 are typical); at most the step rate
  anti_alias_passband_fraction: 0.4    # passband to 0.4 x the DAQ rate (10.24 kHz at 25.6 kHz)...
  anti_alias_stopband_fraction: 0.5    # ...stopband from the DAQ's Nyquist frequency on
  anti_alias_ripple_db: 0.1
  anti_alias_attenuation_db: 80.0
  housing_rigid: false          # true: the housing moves with the journal
  housing_natural_frequency_hz: 2000.0  # the sensor point's mode on its bearing (low kHz)
  housing_damping_ratio: 0.05
  accel_sensitivity_mv_per_g: 100.0     # a typical industrial IEPE accelerometer (docs/sensors.md)
  accel_output_range_v: null    # no clipping (5.0: the sensor's +-5 V swing, +-50 g at 100 mV/g; docs/sensors.md)
  accel_noise_density_ug_per_sqrt_hz: 4.0
  accel_highpass_hz: 0.5
  accel_mounted_resonance_hz: 25000.0
  accel_mounted_damping_ratio: 0.03
  noise_seed: 0
  tacho_pulse_width_deg: 10.0
