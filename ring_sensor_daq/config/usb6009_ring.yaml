# Driver settings of a ring rig: MMA7361L on an NI USB-6009 (RSE, X/Y/Z on ai0..ai2), motor
# on a bench supply set by hand (no AO). Hardware only: the rig's configuration (voltage,
# off-balance mass, eccentricity, masses, motor constants) comes from the thesis setting
# file both the driver and the estimator load, so the two cannot disagree:
#   SETTING=$(ros2 pkg prefix ring_sensor_sim)/share/ring_sensor_sim/config/ring_experiment_1.yaml
#   daq_node --ros-args -r __ns:=/ring1 --params-file $SETTING --params-file usb6009_ring.yaml
#   estimator_node --ros-args -r __ns:=/ring1 --params-file $SETTING \
#       -p source_node:=/ring1/daq_node -p model:=ring
# or: ros2 launch ring_sensor_daq daq_bringup.launch.py namespace:=ring1
/**/daq_node:
  ros__parameters:
    backend: nidaqmx
    daqmx.device: Dev1
    daqmx.ai_channels: [ai0, ai1, ai2]
    daqmx.terminal_config: RSE
    axes: xyz
    vibration_axis: x
    sample_rate: 10000.0        # [Hz] per channel; 3 x 10 kS/s < 48 kS/s aggregate
    chunk_size: 200
    accel_range_g: 6.0          # GS pin high
    adc_min: 0.0
    adc_max: 3.3
    accel_frame_id: ring1_accel
    motor_voltage_max: 3.0
    autostart: false
