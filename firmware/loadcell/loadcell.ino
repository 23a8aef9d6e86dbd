/*
 * loadcell.ino: taut's reference firmware for the load-cell board.
 *
 * One HX711 24-bit ADC per cable (default 2, the base's two winches; up
 * to 4), read by bit-banging (no library), and one text frame per
 * conversion round on the serial line:
 *
 *     $TLC,<seq>,<t_us>,<n>,<raw_1>,...,<raw_n>*<crc>\r\n
 *
 * exactly what taut_core::hw::loadcell::Decoder parses on the host (see
 * docs/LOADCELL_PROTOCOL.md). The board takes no commands: anything the
 * host sends is ignored. Tare and gain live on the host, not here.
 *
 * Wiring, per channel (the order of CHANNELS below is the cable order of
 * raw_1..raw_n, and of loadcell.offset / loadcell.gain on the host):
 *
 *     HX711 VCC  -> the board's logic supply (5 V on an Uno/Mega, 3.3 V on
 *                   a 3.3 V board: DT swings to the HX711's supply, so it
 *                   must match the microcontroller's I/O voltage; boards
 *                   with both VCC and VDD: VDD is the I/O side)
 *     HX711 GND  -> GND
 *     HX711 DT   -> the channel's DOUT pin (one per HX711)
 *     HX711 SCK  -> the channel's SCK pin (may be shared, see CHANNELS)
 *     E+ / E-    -> load cell excitation (often red / black)
 *     A+ / A-    -> load cell signal (often green / white; colours vary,
 *                   check the cell's sheet; swapped signal wires only flip
 *                   the sign of the counts, which calibration absorbs)
 *     B+ / B-    -> unused (channel B is never selected)
 *
 * RATE pin: tied low, the HX711 converts at 10 SPS; tied to DVDD, 80 SPS.
 * Most breakout boards tie it low (some have a solder jumper; on others,
 * cut the trace to GND and wire pin 15 to VCC). Use 80 SPS: the HTLCA
 * loop runs at 500 Hz and holds the latest reading, and the host calls a
 * reading stale once it is older than reading_timeout (0.1 s by default),
 * and 10 SPS frames, nominally 100 ms apart, sit right at that limit. Set
 * HX711_SPS below to what the RATE pin gives: the timeouts follow it.
 *
 * Checking it with a serial terminal (115200 baud, 8N1), e.g.
 *     picocom -b 115200 /dev/ttyACM0      (or the Arduino Serial Monitor)
 * shows about 80 lines a second such as
 *     $TLC,1234,5678901,2,-1200,35011*5085
 * whose counts move when a cable is pulled. No lines: a chip never
 * becomes ready (check DT/SCK/VCC). Counts stuck at 8388607 or -8388608:
 * the input is saturated (a loose A+/A- wire, or overload).
 */

#include <Arduino.h>

// ---------------------------------------------------------------------------
// Configuration

// Must match the host's loadcell.baud (default 115200).
static const unsigned long BAUD = 115200UL;

// What the RATE pin gives: 80 (RATE to DVDD, recommended) or 10 (to GND).
static const unsigned int HX711_SPS = 80;

struct Hx711Pins {
  uint8_t dout;
  uint8_t sck;
};

// One row per cable, in the base's cable order: the HX711's DT and SCK
// pins. Each chip on its own SCK (the default) is read the moment its
// conversion is ready. Chips may share an SCK to save pins ({2, 4},
// {3, 4}, ...): one pulse clocks them all, so they are read together once
// all of them are ready; a faster chip then waits up to a conversion
// period and may finish its next conversion while it is being read (in
// simulation, 1 to 6 % of the reads for 2 to 4 chips whose oscillators
// differ by 1 % each; the datasheet does not say what the chip shifts out
// then). Prefer one SCK per chip where pins allow.
static const Hx711Pins CHANNELS[] = {
  {2, 4},  // cable 1: DT on D2, SCK on D4
  {3, 5},  // cable 2: DT on D3, SCK on D5
  // {6, 7},  // cable 3
  // {8, 9},  // cable 4
};

static const uint8_t N_CHANNELS = sizeof(CHANNELS) / sizeof(CHANNELS[0]);
static_assert(N_CHANNELS >= 1 && N_CHANNELS <= 4, "1 to 4 HX711 channels");

// ---------------------------------------------------------------------------
// Derived limits

// The longest line: "$TLC," seq "," t_us "," n, then "," raw per channel,
// then "*XXXX\r\n". u32 fields take at most 10 digits, a signed 24-bit
// count at most 8 characters ("-8388608"), n one digit.
static const size_t LINE_LEN_MAX = 5 + 10 + 1 + 10 + 1 + 1 + N_CHANNELS * (1 + 8) + 7;
// The host refuses a line whose bytes before '\n' exceed its MAX_LINE.
static_assert(LINE_LEN_MAX - 1 <= 256, "a frame must fit the host's MAX_LINE (256)");
// A frame per conversion must fit the line (8N1: 10 bits a byte), else
// Serial.write blocks, conversions are missed and frames age.
static_assert(LINE_LEN_MAX * 10UL * HX711_SPS <= BAUD, "BAUD too low for the frame rate");

// How long to wait for every chip of a round to be ready [ms]. A few
// conversion periods, and longer than the HX711's settling time after a
// reset (50 ms at 80 SPS, 400 ms at 10 SPS), so only a chip that is really
// absent or stuck times out.
static const unsigned long READY_TIMEOUT_MS = (HX711_SPS >= 80) ? 100UL : 500UL;

// Conversions dropped after power-up or a reset: 4 periods cover the
// datasheet's settling time at either rate, so no unsettled count is sent.
static const uint8_t SETTLE_ROUNDS = 4;

// ---------------------------------------------------------------------------
// State (static: no heap, no String, on a 2 KB-RAM board)

// Counts conversion rounds, not frames sent: a round that is dropped here
// (timeout, settling) still takes a number, so the host sees the gap and
// counts it as lost, as it does for a frame lost on the line.
static uint32_t g_sequence = 0;
// Rounds dropped because a chip never became ready (for a debugger; the
// protocol has no field for it, and any other line would be refused).
static uint32_t g_timeouts = 0;
static uint8_t g_settle = SETTLE_ROUNDS;
// The round being gathered: each channel's newest count, whether it is
// new since the last round, and when the round began [ms].
static int32_t g_raw[N_CHANNELS];
static bool g_fresh[N_CHANNELS];
static unsigned long g_round_start = 0;
static char g_line[LINE_LEN_MAX + 1];

// ---------------------------------------------------------------------------
// The frame's checksum

// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final
// xor), bit by bit: no 512-byte table, and fast enough for ~70 bytes at
// 80 Hz. Check value: "123456789" -> 0x29B1.
static uint16_t crc16_ccitt_false(const uint8_t *bytes, size_t len) {
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < len; i++) {
    crc ^= (uint16_t)((uint16_t)bytes[i] << 8);
    for (uint8_t b = 0; b < 8; b++) {
      crc = (crc & 0x8000U) ? (uint16_t)((crc << 1) ^ 0x1021U) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

// ---------------------------------------------------------------------------
// HX711

// Whether channel k is the first on its SCK: that one stands for the group
// of channels clocked by that pin.
static bool first_on_its_sck(uint8_t k) {
  for (uint8_t j = 0; j < k; j++) {
    if (CHANNELS[j].sck == CHANNELS[k].sck) return false;
  }
  return true;
}

// Whether every chip on this SCK has a conversion ready (DOUT low). A
// shared SCK clocks all its chips at once, so all of them must be.
static bool group_ready(uint8_t sck) {
  for (uint8_t k = 0; k < N_CHANNELS; k++) {
    if (CHANNELS[k].sck == sck && digitalRead(CHANNELS[k].dout) != LOW) return false;
  }
  return true;
}

// SCK high for more than 60 us powers an HX711 down; back low, it restarts
// on channel A, gain 128. Done at start-up too: after a microcontroller
// reset mid-read a chip may have had any number of pulses.
static void reset_chips() {
  for (uint8_t k = 0; k < N_CHANNELS; k++) digitalWrite(CHANNELS[k].sck, HIGH);
  delayMicroseconds(100);
  for (uint8_t k = 0; k < N_CHANNELS; k++) digitalWrite(CHANNELS[k].sck, LOW);
  g_settle = SETTLE_ROUNDS;
  for (uint8_t k = 0; k < N_CHANNELS; k++) g_fresh[k] = false;
  g_round_start = millis();
}

// 24-bit two's complement to int32 by arithmetic (no implementation-
// defined shifts of negative numbers).
static int32_t from_24_bits(uint32_t v) {
  return (v & 0x800000UL) ? (int32_t)v - 0x1000000L : (int32_t)v;
}

// Shifts out one conversion of every chip on this SCK into acc[] (indexed
// by channel): 24 pulses MSB first, then a 25th that selects channel A,
// gain 128 for the next one.
static void read_group(uint8_t sck, uint32_t *acc) {
  for (uint8_t pulse = 0; pulse < 25; pulse++) {
    // Interrupts off only while SCK is high: an interrupt there could
    // stretch the pulse past the datasheet's 50 us (60 us powers the chip
    // down and loses the conversion); the low phase has no upper limit.
    noInterrupts();
    digitalWrite(sck, HIGH);
    delayMicroseconds(1);  // >= 0.2 us high; DOUT is valid 0.1 us after the edge
    if (pulse < 24) {
      for (uint8_t k = 0; k < N_CHANNELS; k++) {
        if (CHANNELS[k].sck != sck) continue;
        acc[k] = (acc[k] << 1) | (digitalRead(CHANNELS[k].dout) == HIGH ? 1UL : 0UL);
      }
    }
    digitalWrite(sck, LOW);
    interrupts();
    delayMicroseconds(1);  // >= 0.2 us low, even on fast ARM cores
  }
}

// Reads every group of chips whose conversion is ready and keeps the
// counts in raw[]; marks those channels fresh. Polled continuously, so
// each chip is read within a loop's time (well under a millisecond, plus
// a Serial.write) of its conversion: read later, a chip could finish its
// next conversion in the middle of being read.
static void poll_chips(int32_t *raw, bool *fresh) {
  for (uint8_t k = 0; k < N_CHANNELS; k++) {
    if (!first_on_its_sck(k) || !group_ready(CHANNELS[k].sck)) continue;
    uint32_t acc[N_CHANNELS];
    for (uint8_t j = 0; j < N_CHANNELS; j++) acc[j] = 0;
    read_group(CHANNELS[k].sck, acc);
    for (uint8_t j = k; j < N_CHANNELS; j++) {
      if (CHANNELS[j].sck != CHANNELS[k].sck) continue;
      raw[j] = from_24_bits(acc[j]);
      fresh[j] = true;
    }
  }
}

// ---------------------------------------------------------------------------
// The frame

// Adds snprintf's result to the length; false if the text did not fit.
static bool advance(int written, size_t size, size_t *len) {
  if (written < 0 || (size_t)written >= size - *len) return false;
  *len += (size_t)written;
  return true;
}

// Writes the frame's line into buf; its length, or 0 if it did not fit
// (then nothing is sent: a truncated frame would only be refused).
// Casts to long / unsigned long: int32_t is int on some cores and long on
// others, and %ld / %lu must match the argument's type exactly.
static size_t format_frame(char *buf, size_t size, uint32_t seq, uint32_t t_us,
                           const int32_t *raw, uint8_t n) {
  size_t len = 0;
  if (!advance(snprintf(buf, size, "$TLC,%lu,%lu,%u", (unsigned long)seq,
                        (unsigned long)t_us, (unsigned)n),
               size, &len))
    return 0;
  for (uint8_t k = 0; k < n; k++) {
    if (!advance(snprintf(buf + len, size - len, ",%ld", (long)raw[k]), size, &len)) return 0;
  }
  // The checksum covers the bytes between '$' and '*'.
  const uint16_t crc = crc16_ccitt_false((const uint8_t *)buf + 1, len - 1);
  if (!advance(snprintf(buf + len, size - len, "*%04X\r\n", (unsigned)crc), size, &len)) return 0;
  return len;
}

// ---------------------------------------------------------------------------

void setup() {
  Serial.begin(BAUD);
  // No wait for a USB host (while (!Serial)): the board runs the same
  // whether or not anyone listens. No banner either: the host counts every
  // line that is not a frame as refused.
  for (uint8_t k = 0; k < N_CHANNELS; k++) {
    // A pull-up so that a missing HX711 reads "not ready" (and times out)
    // instead of a floating pin yielding random counts. DOUT is push-pull,
    // so the pull-up does not disturb a present chip.
    pinMode(CHANNELS[k].dout, INPUT_PULLUP);
    pinMode(CHANNELS[k].sck, OUTPUT);
    digitalWrite(CHANNELS[k].sck, LOW);
  }
  reset_chips();
}

// A round is complete when every channel has a new conversion (a chip
// that converted twice meanwhile gives its newest). Chips run on their own
// oscillators, a few percent apart, so rounds come at the slowest chip's
// rate.
void loop() {
  poll_chips(g_raw, g_fresh);
  bool complete = true;
  for (uint8_t k = 0; k < N_CHANNELS; k++) complete = complete && g_fresh[k];
  if (!complete) {
    if (millis() - g_round_start >= READY_TIMEOUT_MS) {
      // A chip never became ready: send nothing rather than its previous
      // count again. The host ages frames by their arrival, so silence
      // makes the reading go stale, while a repeated count would look
      // fresh. The round still takes a sequence number: the host sees a
      // gap.
      g_sequence++;
      g_timeouts++;
      reset_chips();
    }
    return;
  }
  // The round's time: its last conversion has just been read.
  const uint32_t t_us = (uint32_t)micros();  // wraps every 71.6 min, as on the host
  const uint32_t seq = g_sequence++;
  for (uint8_t k = 0; k < N_CHANNELS; k++) g_fresh[k] = false;
  g_round_start = millis();
  if (g_settle > 0) {
    g_settle--;
    return;
  }
  // Saturated counts (8388607, -8388608) are sent as they are: they are
  // what the ADC says, and the host decides what an out-of-range reading
  // means.
  const size_t len = format_frame(g_line, sizeof(g_line), seq, t_us, g_raw, N_CHANNELS);
  if (len > 0) Serial.write((const uint8_t *)g_line, len);
}
