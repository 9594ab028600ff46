# gearbox-sim: housing accelerometers and a tachometer (docs/MODEL.md,
# Sensors). Layered on a full configuration, e.g. the paper example:
#   gearbox-sim simulate --duration 10 --ros-args --params-file launch_configs/sensors_example.yaml
# Every key of `sensors:` is shown; all but angle_deg may be left out (the
# defaults are in the comments). Without a `sensors:` section the program
# keeps only the ring accelerometer on `vibration`.
gearbox_sim:
  ros__parameters:
    simulation:
      vibration_sample_rate_hz: 51200.0   # one sample clock: equal to sensors.sample_rate_hz
    sensors:
      sample_rate_hz: 51200.0     # every channel, and the vibration topic (default: simulation.vibration_sample_rate_hz)
      noise_seed: 1               # noise streams per channel from this seed (default 0)
      anti_alias_oversampling: 1  # 1 (default): point samples; 4: sample at 4x, low-pass, decimate, as a DAQ does
      accelerometers:             # named entries; channel <name>_m_per_s2 (or <name>_v with a sensitivity)
        top:
          angle_deg: 90.0         # on the housing, fixed frame, from +x counter-clockwise; +y is up
          direction: radial       # radial (default) | tangential (counter-clockwise)
          window: hann            # hann (default) | gaussian: path weight as a planet passes
          window_width_deg: 120.0 # full width (gaussian: at half maximum); default 360 / planets.count
          rigid_body_gain: 1.0    # the ring's lumped acceleration; 0 = transmission paths only (default 1)
          ring_path_gain_m_per_s2_per_n: 3.6e-5   # ring-planet mesh force; default 1 / ring.mass_kg
          sun_path_gain_m_per_s2_per_n: 9.0e-6    # sun-planet, via planet and ring; default 0.25 x ring
          noise_rms_m_per_s2: 0.01               # input-referred white noise (default 0)
          range_m_per_s2: 490.0                  # saturates at +-50 g (default: never)
          sensitivity_v_per_m_per_s2: 0.0102     # 100 mV/g: the channel is in V (default: m/s^2)
          adc_bits: 24                           # quantisation (default: none), with
          adc_full_scale: 5.0                    # +-5 V (in the channel's unit)
        side:
          angle_deg: 0.0
          direction: tangential
          window: gaussian
          window_width_deg: 60.0
      tacho:
        enabled: true             # default true once sensors.tacho is given
        carrier_mark_deg: 0.0     # carrier angle of the once-per-revolution pulse (default 0)
        sun_pulses: true          # also once per sun revolution (default false)
