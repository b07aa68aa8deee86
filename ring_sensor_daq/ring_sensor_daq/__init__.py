"""Lifecycle driver publishing ring-sensor accelerometer and motor topics from real hardware (NI-DAQmx, serial MCU stream, file replay)."""
