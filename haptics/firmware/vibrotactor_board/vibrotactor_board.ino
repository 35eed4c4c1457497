// Magupta vibrotactor board: twelve tactors driven with a 250 Hz carrier, our frame protocol over serial.
//
// Board: an ATmega328P Arduino (Uno, Nano, Pro Mini 5 V / 16 MHz). Tactors 0-11 on digital pins 2-13, each
// through a low-side driver (see README.md). The host talks over the USB serial port or an HC-05/HC-06 Bluetooth
// module on pins 0/1, at 115200 baud.
//
// Protocol (docs/haptics.md; the host side is haptics/devices/board_protocol.py):
//   frame = A5, LEN (payload bytes, 0..64), CMD, PAYLOAD, CRC-8 (poly 0x07, init 0) over LEN, CMD, PAYLOAD
//   host -> board: 01 SET (one intensity byte per tactor), 02 STOP_ALL, 03 PING (seq), 04 VERSION
//   board -> host: 83 PONG (seq), 84 VERSION_REPLY (proto, tactors, carrier Hz u16 LE, watchdog ms u16 LE, name),
//                  86 WATCHDOG (the host fell silent: every motor off), 8F ERROR (1 CRC, 2 command, 3 length)
//
// Safety: no valid frame for WATCHDOG_MS -> every motor off (the host repeats SET every 40 ms); the AVR's own
// watchdog resets the board if this loop ever hangs (after a reset every pin is an input: every motor off).
//
// Licence: GPL-3.0-or-later, as the rest of Magupta.

#include <avr/interrupt.h>
#include <avr/wdt.h>

#define PROTOCOL_VERSION 1
#define TACTORS 12
#define CARRIER_HZ 250
#define CARRIER_STEPS 32            // timer ticks per carrier period: an 8 kHz timer
#define WATCHDOG_MS 100
#define MAX_PAYLOAD 64
#define BAUD 115200

#define SYNC 0xA5
#define CMD_SET 0x01
#define CMD_STOP_ALL 0x02
#define CMD_PING 0x03
#define CMD_VERSION 0x04
#define CMD_PONG 0x83
#define CMD_VERSION_REPLY 0x84
#define CMD_WATCHDOG 0x86
#define CMD_ERROR 0x8F
#define ERR_CRC 1
#define ERR_COMMAND 2
#define ERR_LENGTH 3

static const char FIRMWARE_NAME[] = "magupta-vibrotactor 1.0";

// How many of the CARRIER_STEPS ticks each tactor is driven (0..16: half the period at full intensity).
volatile uint8_t on_steps[TACTORS];
volatile uint8_t carrier_step = 0;
unsigned long last_valid_ms = 0;
bool any_on = false;

// --- the carrier: Timer1 at 8 kHz ------------------------------------------------------------------------------
ISR(TIMER1_COMPA_vect) {
  uint8_t step = carrier_step;
  carrier_step = (step + 1) & (CARRIER_STEPS - 1);
  uint8_t d = PORTD & 0x03;           // keep pins 0/1 (the serial port)
  uint8_t b = PORTB & 0xC0;           // keep PB6/PB7 (the crystal)
  for (uint8_t i = 0; i < 6; i++) {   // tactors 0-5: pins 2-7 = PD2..PD7
    if (step < on_steps[i]) d |= (1 << (i + 2));
  }
  for (uint8_t i = 0; i < 6; i++) {   // tactors 6-11: pins 8-13 = PB0..PB5
    if (step < on_steps[i + 6]) b |= (1 << i);
  }
  PORTD = d;
  PORTB = b;
}

static void carrier_start() {
  cli();
  TCCR1A = 0;
  TCCR1B = (1 << WGM12) | (1 << CS11);                         // CTC, prescaler 8
  OCR1A = (F_CPU / 8 / ((uint32_t)CARRIER_HZ * CARRIER_STEPS)) - 1;  // 16 MHz: 249 -> 8 kHz
  TIMSK1 = (1 << OCIE1A);
  sei();
}

static uint8_t steps_for(uint8_t intensity) {
  return (uint8_t)(((uint16_t)intensity * (CARRIER_STEPS / 2) + 127) / 255);
}

static void all_off() {
  for (uint8_t i = 0; i < TACTORS; i++) on_steps[i] = 0;
  any_on = false;
}

// --- frames ------------------------------------------------------------------------------------------------
static uint8_t crc8_update(uint8_t crc, uint8_t byte) {
  crc ^= byte;
  for (uint8_t k = 0; k < 8; k++) crc = (crc & 0x80) ? (uint8_t)((crc << 1) ^ 0x07) : (uint8_t)(crc << 1);
  return crc;
}

static void send_frame(uint8_t cmd, const uint8_t *payload, uint8_t length) {
  uint8_t crc = crc8_update(crc8_update(0, length), cmd);
  Serial.write(SYNC);
  Serial.write(length);
  Serial.write(cmd);
  for (uint8_t i = 0; i < length; i++) {
    Serial.write(payload[i]);
    crc = crc8_update(crc, payload[i]);
  }
  Serial.write(crc);
}

static void send_error(uint8_t code) { send_frame(CMD_ERROR, &code, 1); }

static void handle(uint8_t cmd, const uint8_t *payload, uint8_t length) {
  switch (cmd) {
    case CMD_SET: {
      if (length < 1 || length > TACTORS) { send_error(ERR_LENGTH); return; }
      bool on = false;
      for (uint8_t i = 0; i < TACTORS; i++) {
        uint8_t s = i < length ? steps_for(payload[i]) : 0;
        on_steps[i] = s;
        on = on || s;
      }
      any_on = on;
      break;
    }
    case CMD_STOP_ALL:
      all_off();
      break;
    case CMD_PING:
      send_frame(CMD_PONG, payload, length ? 1 : 0);
      break;
    case CMD_VERSION: {
      uint8_t reply[6 + sizeof(FIRMWARE_NAME) - 1];
      reply[0] = PROTOCOL_VERSION;
      reply[1] = TACTORS;
      reply[2] = CARRIER_HZ & 0xFF; reply[3] = CARRIER_HZ >> 8;
      reply[4] = WATCHDOG_MS & 0xFF; reply[5] = WATCHDOG_MS >> 8;
      for (uint8_t i = 0; i < sizeof(FIRMWARE_NAME) - 1; i++) reply[6 + i] = FIRMWARE_NAME[i];
      send_frame(CMD_VERSION_REPLY, reply, sizeof(reply));
      break;
    }
    default:
      send_error(ERR_COMMAND);
  }
}

// The parser: 0 wait for sync, 1 length, 2 command, 3 payload, 4 CRC.
static uint8_t state = 0, length = 0, cmd = 0, received = 0, crc = 0;
static uint8_t payload[MAX_PAYLOAD];

static void feed(uint8_t byte) {
  switch (state) {
    case 0:
      if (byte == SYNC) state = 1;
      break;
    case 1:
      if (byte > MAX_PAYLOAD) { state = (byte == SYNC) ? 1 : 0; break; }
      length = byte; crc = crc8_update(0, byte); state = 2;
      break;
    case 2:
      cmd = byte; crc = crc8_update(crc, byte); received = 0;
      state = length ? 3 : 4;
      break;
    case 3:
      payload[received++] = byte; crc = crc8_update(crc, byte);
      if (received == length) state = 4;
      break;
    case 4:
      state = 0;
      if (byte != crc) { send_error(ERR_CRC); break; }
      last_valid_ms = millis();
      handle(cmd, payload, length);
      break;
  }
}

void setup() {
  wdt_disable();
  all_off();
  for (uint8_t pin = 2; pin <= 13; pin++) {
    digitalWrite(pin, LOW);
    pinMode(pin, OUTPUT);
  }
  Serial.begin(BAUD);
  carrier_start();
  last_valid_ms = millis();
  wdt_enable(WDTO_250MS);
}

void loop() {
  wdt_reset();
  while (Serial.available() > 0) feed((uint8_t)Serial.read());
  if (any_on && (unsigned long)(millis() - last_valid_ms) >= WATCHDOG_MS) {
    all_off();
    send_frame(CMD_WATCHDOG, 0, 0);
  }
}
