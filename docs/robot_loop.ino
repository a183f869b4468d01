// The robot side of swarmshaper's wheel-command protocol (docs/lab.md), as an
// Arduino-style loop for an ESP32/ESP8266 with WiFiUdp.  Motor and Wi-Fi set-up are
// left to the board (setMotors is yours); everything else is the protocol.
#include <WiFi.h>
#include <WiFiUdp.h>

const uint16_t ROBOT_ID = 0;          // this robot's id
const uint16_t PORT_BASE = 47000;     // it listens on PORT_BASE + ROBOT_ID
const float MAX_SPEED = 1.0;          // m/s, the robot's own clip
const unsigned long WATCHDOG_MS = 500;

WiFiUDP udp;
uint32_t lastSeq = 0;
unsigned long lastAcceptMs = 0;
bool everAccepted = false, stopped = false;
float wheelL = 0, wheelR = 0;

void setMotors(float left, float right);  // yours: m/s to PWM, with the dead zone

uint16_t crc16(const uint8_t *d, size_t n) {  // CRC-16/CCITT-FALSE
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; i++) {
    crc ^= (uint16_t)d[i] << 8;
    for (int b = 0; b < 8; b++) crc = (crc & 0x8000) ? (crc << 1) ^ 0x1021 : crc << 1;
  }
  return crc;
}

void setup() {
  // WiFi.begin(...); wait for the connection
  udp.begin(PORT_BASE + ROBOT_ID);
}

void loop() {
  uint8_t m[28];
  int n = udp.parsePacket();
  if (n > 0) {
    int got = udp.read(m, sizeof m);
    uint16_t crc;
    memcpy(&crc, m + 26, 2);                       // little-endian on these boards
    bool ok = n == 28 && got == 28 && m[0] == 'S' && m[1] == 'W' && m[2] == 1 &&
              m[3] >= 1 && m[3] <= 3 && crc16(m, 26) == crc;
    uint16_t id; uint32_t seq; float l, r;
    memcpy(&id, m + 4, 2); memcpy(&seq, m + 6, 4); memcpy(&l, m + 18, 4); memcpy(&r, m + 22, 4);
    if (ok && id == ROBOT_ID && seq > lastSeq) {   // drop stale, duplicated, out of order
      lastSeq = seq; lastAcceptMs = millis(); everAccepted = true;
      if (m[3] == 2) { stopped = true; wheelL = wheelR = 0; }       // emergency stop: latch
      else if (m[3] == 3) { stopped = false; }                       // resume
      else if (!stopped) {
        wheelL = constrain(l, -MAX_SPEED, MAX_SPEED);
        wheelR = constrain(r, -MAX_SPEED, MAX_SPEED);
      }
      m[3] = 4;                                    // ack: same seq and send time,
      memcpy(m + 18, &wheelL, 4); memcpy(m + 22, &wheelR, 4);   // the speeds applied
      crc = crc16(m, 26); memcpy(m + 26, &crc, 2);
      udp.beginPacket(udp.remoteIP(), udp.remotePort()); udp.write(m, 28); udp.endPacket();
    }
  }
  if (!everAccepted || millis() - lastAcceptMs > WATCHDOG_MS) wheelL = wheelR = 0;  // watchdog
  setMotors(wheelL, wheelR);
}
