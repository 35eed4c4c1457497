// Runs haptics/firmware/vibrotactor_board/vibrotactor_board.ino on the host. One command a line on stdin:
//   T <ms>     the clock        B <hex>  bytes arrive on the serial port      L  one turn of loop()
//   I <n>      n timer ticks; prints the tactors' drive, one 0/1 string per tick
//   S          prints each tactor's on-steps      O  prints (and clears) what the board sent, as hex
#include "Arduino.h"
#include <cstdio>
#include <cstring>
#include <string>
#include <iostream>

volatile uint8_t PORTD = 0, PORTB = 0, TCCR1A = 0, TCCR1B = 0, TIMSK1 = 0;
volatile uint16_t OCR1A = 0;
unsigned long fake_millis = 0;
FakeSerial Serial;

#include "../../../haptics/firmware/vibrotactor_board/vibrotactor_board.ino"

int main() {
  setup();
  std::string line;
  while (std::getline(std::cin, line)) {
    if (line.empty()) continue;
    char c = line[0];
    const char *arg = line.c_str() + (line.size() > 1 ? 2 : 1);
    if (c == 'T') fake_millis = strtoul(arg, nullptr, 10);
    else if (c == 'B') {
      for (size_t i = 0; arg[i] && arg[i + 1]; i += 2) {
        char byte[3] = {arg[i], arg[i + 1], 0};
        Serial.in.push_back((uint8_t)strtoul(byte, nullptr, 16));
      }
    } else if (c == 'L') loop();
    else if (c == 'I') {
      int n = atoi(arg);
      std::string ticks;
      for (int k = 0; k < n; k++) {
        TIMER1_COMPA_vect();
        for (int t = 0; t < TACTORS; t++) {
          bool on = t < 6 ? (PORTD >> (t + 2)) & 1 : (PORTB >> (t - 6)) & 1;
          ticks += on ? '1' : '0';
        }
        ticks += ' ';
      }
      std::cout << ticks << "\n";
    } else if (c == 'S') {
      for (int t = 0; t < TACTORS; t++) std::cout << (int)on_steps[t] << (t + 1 < TACTORS ? " " : "\n");
    } else if (c == 'O') {
      char hex[3];
      while (!Serial.out.empty()) { snprintf(hex, 3, "%02x", Serial.out.front()); std::cout << hex; Serial.out.pop_front(); }
      std::cout << "\n";
    }
    std::cout.flush();
  }
  return 0;
}
