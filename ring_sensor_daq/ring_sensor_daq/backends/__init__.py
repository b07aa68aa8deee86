"""DAQ backends behind ring_sensor_daq.device.Device: serial_backend, replay, nidaqmx_backend.

Each is imported only when chosen (ring_sensor_daq.device.make_device)."""
