// The 67-token vocabulary and the 256-token layout of one observation (docs/design.md 5; the
// MAPF-GPT training observation). tokenizer/vocab.py is the Python side of the same table.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>

namespace tokenizer {

// Token ids.
constexpr int kValueLimit = 20;       // values -20..+20 have their own ids
constexpr uint8_t kValueZero = 20;    // id of value v is kValueZero + v
constexpr uint8_t kBlocked = 41;      // -80: obstacle, off-grid or unreachable
constexpr uint8_t kFarBelow = 42;     // -40: a cost difference below -20
constexpr uint8_t kFarAbove = 43;     // +40: a cost difference above +20
constexpr uint8_t kNoMove = 44;       // history `n`; action a (0..4) has id kNoMove + 1 + a
constexpr uint8_t kGreedyZero = 50;   // greedy bits b (0..15) have id kGreedyZero + b
constexpr uint8_t kPad = 66;          // `!`
constexpr int kVocabSize = 67;

// Layout.
constexpr int kWindowRadius = 5;
constexpr int kWindowSide = 2 * kWindowRadius + 1;
constexpr int kWindowCells = kWindowSide * kWindowSide;  // tokens 0..120
constexpr int kWindowCentre = kWindowCells / 2;
constexpr int kNumSlots = 13;
constexpr int kSlotTokens = 10;  // drow, dcol, goal drow, goal dcol, h1..h5, greedy
constexpr int kSlotsBegin = kWindowCells;
constexpr int kHistoryLength = 5;
constexpr int kNumTokens = 256;  // tokens 251..255 are padding

// A cost-to-go difference: exact within [-20, 20], otherwise only its sign. Branch-free (a
// clamp and a table), since a window's differences go either way at random.
inline uint8_t cost_token(int difference) {
  static constexpr auto kTokens = [] {
    std::array<uint8_t, 2 * kValueLimit + 3> tokens{};  // differences -21..21
    for (int v = -kValueLimit; v <= kValueLimit; ++v) tokens[v + kValueLimit + 1] = kValueZero + v;
    tokens.front() = kFarBelow;
    tokens.back() = kFarAbove;
    return tokens;
  }();
  return kTokens[std::clamp(difference, -kValueLimit - 1, kValueLimit + 1) + kValueLimit + 1];
}

// A relative coordinate, clamped to [-20, 20].
inline uint8_t offset_token(int offset) {
  if (offset > kValueLimit) offset = kValueLimit;
  if (offset < -kValueLimit) offset = -kValueLimit;
  return static_cast<uint8_t>(kValueZero + offset);
}

// One history entry: an action id 0..4, or -1 for "no move yet".
inline uint8_t history_token(int action) { return static_cast<uint8_t>(kNoMove + 1 + action); }

inline bool in_window(int drow, int dcol) {
  return drow >= -kWindowRadius && drow <= kWindowRadius && dcol >= -kWindowRadius &&
         dcol <= kWindowRadius;
}

inline int window_index(int drow, int dcol) {
  return (drow + kWindowRadius) * kWindowSide + (dcol + kWindowRadius);
}

}  // namespace tokenizer
