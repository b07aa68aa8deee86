// ring_sensor_stream.ino -- reference firmware for the ring-sensor serial DAQ backend.
//
// Samples the MMA7361L accelerometer outputs (X, Y, Z) with the MCU's ADC on a hardware
// timer and streams frames of ring_sensor_daq/doc/frame_format.md (version 1) over USB
// serial. Accepts "V <volts>\n" to set the motor voltage through a PWM pin driving a
// motor driver (logic-level MOSFET or H-bridge powered from the bench supply).
//
// Written for a 32-bit board with a 12-bit ADC and native USB (Teensy 3.x/4.x with
// IntervalTimer; adapt the timer for SAMD21/RP2040). NOT compiled or run on hardware by
// the project yet (see ring_sensor_daq/README.md): treat it as a specification in C++.
//
// Wiring (Pololu MMA7361L carrier, 3.3 V board):
//   MMA7361L VDD -> 3V3, GND -> GND, SL (sleep) -> 3V3 (awake),
//   GS (g-select) -> GND for 1.5 g (800 mV/g) or 3V3 for 6 g (206 mV/g),
//   X -> A0, Y -> A1, Z -> A2. ADC reference = 3.3 V (the sensor is ratiometric to VDD).
//   Motor driver input -> pin MOTOR_PWM_PIN; motor supply from the bench supply.

#include <Arduino.h>

static const uint8_t  CHANNELS = 3;           // axes in driver order: x, y, z
static const uint8_t  ADC_PINS[CHANNELS] = {A0, A1, A2};
static const uint8_t  ADC_BITS = 12;
static const uint16_t VREF_MV = 3300;
static const float    SAMPLE_RATE = 5000.0f;  // Hz per channel (15 kS/s aggregate)
static const uint16_t FRAME_SAMPLES = 100;    // samples per channel per frame (<= 1024)
static const uint8_t  MOTOR_PWM_PIN = 5;
static const float    MOTOR_SUPPLY_V = 5.0f;  // PWM duty 100 % = this voltage at the motor
static const float    MOTOR_MAX_V = 5.0f;     // never command more

static const uint8_t  HEADER_SIZE = 26;
static const size_t   FRAME_SIZE = HEADER_SIZE + 2u * CHANNELS * FRAME_SAMPLES + 4u;

// Double buffer: the timer ISR fills one block while loop() sends the other.
static volatile uint16_t samples[2][FRAME_SAMPLES * CHANNELS];
static volatile uint16_t fill_pos = 0;
static volatile uint8_t  fill_buf = 0;
static volatile int8_t   ready_buf = -1;       // block ready to send, or -1
static volatile uint32_t overruns = 0;         // blocks overwritten before sent
static volatile uint64_t ready_index = 0;      // first_sample_index of the ready block
static volatile uint64_t sample_count = 0;     // samples per channel taken since boot

static uint32_t sequence = 0;
static uint8_t  frame[FRAME_SIZE];

#if defined(TEENSYDUINO)
IntervalTimer sampler;
#endif

// CRC-32/ISO-HDLC, bitwise (reflected 0xEDB88320, init and xorout 0xFFFFFFFF).
static uint32_t crc32(const uint8_t *data, size_t len) {
  uint32_t crc = 0xFFFFFFFFu;
  for (size_t i = 0; i < len; ++i) {
    crc ^= data[i];
    for (uint8_t b = 0; b < 8; ++b) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return crc ^ 0xFFFFFFFFu;
}

static void put16(uint8_t *p, uint16_t v) { p[0] = v; p[1] = v >> 8; }
static void put32(uint8_t *p, uint32_t v) { for (int i = 0; i < 4; ++i) p[i] = v >> (8 * i); }
static void put64(uint8_t *p, uint64_t v) { for (int i = 0; i < 8; ++i) p[i] = v >> (8 * i); }

// Timer ISR: one sample of every channel (the channels are a few us apart; at 5 kHz
// that skew is < 2 % of a period and identical in every frame).
static void sample_isr() {
  uint16_t base = fill_pos * CHANNELS;
  for (uint8_t c = 0; c < CHANNELS; ++c) samples[fill_buf][base + c] = analogRead(ADC_PINS[c]);
  ++sample_count;
  if (++fill_pos == FRAME_SAMPLES) {
    if (ready_buf >= 0) ++overruns;   // loop() too slow: that block is lost (seq gap shows it)
    ready_buf = fill_buf;
    ready_index = sample_count - FRAME_SAMPLES;
    fill_buf ^= 1;
    fill_pos = 0;
  }
}

static void send_frame(uint8_t buf, uint64_t first_index) {
  frame[0] = 0xA5; frame[1] = 0x5A;
  frame[2] = 1;                         // version
  frame[3] = 0;                         // flags: unsigned samples
  put32(frame + 4, sequence);
  put64(frame + 8, first_index);
  float rate = SAMPLE_RATE;
  memcpy(frame + 16, &rate, 4);         // little-endian IEEE-754 on ARM
  put16(frame + 20, FRAME_SAMPLES);
  frame[22] = CHANNELS;
  frame[23] = ADC_BITS;
  put16(frame + 24, VREF_MV);
  uint8_t *p = frame + HEADER_SIZE;
  for (uint16_t i = 0; i < FRAME_SAMPLES * CHANNELS; ++i, p += 2) put16(p, samples[buf][i]);
  put32(p, crc32(frame + 2, (size_t)(p - (frame + 2))));
  Serial.write(frame, FRAME_SIZE);
  ++sequence;                           // a frame lost to an overrun still used its number
}

static void set_motor_voltage(float volts) {
  if (!(volts >= 0.0f)) volts = 0.0f;   // also catches NaN
  if (volts > MOTOR_MAX_V) volts = MOTOR_MAX_V;
  analogWrite(MOTOR_PWM_PIN, (int)(volts / MOTOR_SUPPLY_V * 255.0f + 0.5f));
}

static char line[32];
static uint8_t line_len = 0;

static void poll_commands() {
  while (Serial.available() > 0) {
    char ch = (char)Serial.read();
    if (ch == '\n') {
      line[line_len] = 0;
      if (line_len > 2 && line[0] == 'V' && line[1] == ' ') set_motor_voltage(atof(line + 2));
      line_len = 0;
    } else if (line_len < sizeof(line) - 1) {
      line[line_len++] = ch;
    } else {
      line_len = 0;                     // overlong line: drop it
    }
  }
}

void setup() {
  Serial.begin(921600);                 // ignored by native USB CDC
  analogReadResolution(ADC_BITS);
  pinMode(MOTOR_PWM_PIN, OUTPUT);
  set_motor_voltage(0.0f);
#if defined(TEENSYDUINO)
  sampler.begin(sample_isr, 1.0e6f / SAMPLE_RATE);
#endif
}

void loop() {
#if !defined(TEENSYDUINO)
  // fallback without a hardware timer: micros()-paced, jittery; replace with a timer ISR
  static uint32_t next_us = micros();
  const uint32_t period_us = (uint32_t)(1.0e6f / SAMPLE_RATE);
  if ((int32_t)(micros() - next_us) >= 0) { next_us += period_us; sample_isr(); }
#endif
  int8_t buf;
  uint64_t first;
  noInterrupts();
  buf = ready_buf;
  first = ready_index;
  ready_buf = -1;
  interrupts();
  if (buf >= 0) {
    // the block stays valid while the ISR fills the other one (one frame period)
    send_frame((uint8_t)buf, first);
  }
  poll_commands();
}
