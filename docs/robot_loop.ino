// The robot side of swarmshaper's wheel-command protocol, version 2 (docs/lab.md), as an
// Arduino-style loop for an ESP32 with WiFiUdp.  Motor and Wi-Fi set-up are left to the
// board (setMotors is yours); everything else is the protocol.
//
// Needs the "Crypto" library by Rhys Weatherley (Arduino Library Manager; github.com/
// rweather/arduinolibs): SHA256.h with resetHMAC / update / finalizeHMAC.  Preferences.h
// (non-volatile storage) comes with the ESP32 Arduino core.  Not compiled or run on
// hardware here: a sketch of what the firmware must do, in the order it must do it.
#include <WiFi.h>
#include <WiFiUdp.h>
#include <Preferences.h>
#include <SHA256.h>

const uint16_t ROBOT_ID = 0;          // this robot's id
const uint16_t PORT_BASE = 47000;     // it listens on PORT_BASE + ROBOT_ID
const float MAX_SPEED = 1.0;          // m/s, the robot's own clip
const unsigned long WATCHDOG_MS = 500;

// The key of [link] key_file, the same bytes (its hex, two digits a byte).  Anyone who
// can read this firmware has the key: keep the source and the binaries private.
const uint8_t KEY[32] = {0x00 /* , ... 32 bytes of lab.key ... */};
// session_first_seq() when this robot was given the key, e.g.
//   python -c "from swarmshaper.lab.link import session_first_seq as s; print(s())"
// A new robot refuses every datagram numbered below it (recordings of earlier runs).
const uint32_t PROVISIONED_SEQ = 0;

const size_t SIZE = 50, BODY = 34, TAG = 16;   // the layout of docs/lab.md
WiFiUDP udp;
Preferences prefs;
uint32_t lastSeq = 0;                 // the last accepted sequence number
uint8_t nonce[8];                     // the current run's nonce
bool haveNonce = false;
unsigned long lastAcceptMs = 0;
bool everAccepted = false, stopped = false;
float wheelL = 0, wheelR = 0;

void setMotors(float left, float right);  // yours: m/s to PWM, with the dead zone

// The first 16 bytes of HMAC-SHA256(KEY, d[0..n-1]).
void tag16(const uint8_t *d, size_t n, uint8_t out[TAG]) {
  SHA256 h;
  h.resetHMAC(KEY, sizeof KEY);
  h.update(d, n);
  h.finalizeHMAC(KEY, sizeof KEY, out, TAG);
}

// Constant time: a forger learns nothing from how long the comparison took.
bool sameTag(const uint8_t *a, const uint8_t *b) {
  uint8_t diff = 0;
  for (size_t i = 0; i < TAG; i++) diff |= a[i] ^ b[i];
  return diff == 0;
}

void setup() {
  // WiFi.begin(...); wait for the connection
  prefs.begin("swarmshaper", false);
  lastSeq = prefs.getUInt("seq", 0);          // saved with the last accepted resume
  if (lastSeq < PROVISIONED_SEQ) lastSeq = PROVISIONED_SEQ;
  udp.begin(PORT_BASE + ROBOT_ID);
}

void loop() {
  uint8_t m[SIZE + 1], want[TAG];
  int n = udp.parsePacket();
  if (n > 0) {
    int got = udp.read(m, sizeof m);             // one byte more: a longer datagram is refused
    // 1. framing: length, magic, version (a version 1 datagram is 28 bytes)
    bool ok = n == (int)SIZE && got == (int)SIZE && m[0] == 'S' && m[1] == 'W' && m[2] == 2;
    // 2. the tag, before any other field is read
    if (ok) { tag16(m, BODY, want); ok = sameTag(want, m + BODY); }
    uint16_t id; uint32_t seq; float l, r;
    memcpy(&id, m + 4, 2); memcpy(&seq, m + 6, 4);
    memcpy(&l, m + 26, 4); memcpy(&r, m + 30, 4);             // little-endian on these boards
    // 3. fields; 4. a fresh sequence number (stale, duplicated, replayed: dropped)
    ok = ok && m[3] >= 1 && m[3] <= 3 && isfinite(l) && isfinite(r) && id == ROBOT_ID &&
         seq > lastSeq;
    // 5. this run's nonce, unless it is a resume: that starts the new run
    bool sameRun = haveNonce && memcmp(m + 10, nonce, 8) == 0;
    if (ok && (sameRun || m[3] == 3)) {
      lastSeq = seq; lastAcceptMs = millis(); everAccepted = true;
      if (m[3] == 2) { stopped = true; wheelL = wheelR = 0; }       // emergency stop: latch
      else if (m[3] == 3) {                                          // resume, a session start
        stopped = false;
        memcpy(nonce, m + 10, 8); haveNonce = true;
        prefs.putUInt("seq", seq);             // a few flash writes a run
      } else if (!stopped) {
        wheelL = constrain(l, -MAX_SPEED, MAX_SPEED);
        wheelR = constrain(r, -MAX_SPEED, MAX_SPEED);
      }
      m[3] = 4;                                // ack: same seq, nonce and send time,
      memcpy(m + 26, &wheelL, 4); memcpy(m + 30, &wheelR, 4);   // the speeds applied,
      tag16(m, BODY, m + BODY);                // tagged under the key
      udp.beginPacket(udp.remoteIP(), udp.remotePort()); udp.write(m, SIZE); udp.endPacket();
    }
  }
  if (!everAccepted || millis() - lastAcceptMs > WATCHDOG_MS) wheelL = wheelR = 0;  // watchdog
  setMotors(wheelL, wheelR);
}
