// Just enough of the Arduino core (and the AVR registers the sketch touches) to run the firmware on the host:
// the test feeds it bytes and a clock, and reads what it answers and what its pins do.
#pragma once
#include <stdint.h>
#include <stddef.h>
#include <deque>

#define F_CPU 16000000UL
#define OUTPUT 1
#define LOW 0
#define ISR(vector) void vector(void)

extern volatile uint8_t PORTD, PORTB, TCCR1A, TCCR1B, TIMSK1;
extern volatile uint16_t OCR1A;
#define WGM12 3
#define CS11 1
#define OCIE1A 1

extern unsigned long fake_millis;
inline unsigned long millis() { return fake_millis; }
inline void cli() {}
inline void sei() {}
inline void pinMode(uint8_t, uint8_t) {}
inline void digitalWrite(uint8_t, uint8_t) {}

struct FakeSerial {
  std::deque<uint8_t> in, out;
  void begin(unsigned long) {}
  int available() { return (int)in.size(); }
  int read() { int b = in.front(); in.pop_front(); return b; }
  size_t write(uint8_t b) { out.push_back(b); return 1; }
};
extern FakeSerial Serial;
