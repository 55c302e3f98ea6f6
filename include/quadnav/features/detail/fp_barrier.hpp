/// @file
/// A register barrier that stops the compiler from fusing a multiply into a following add
/// (FMA contraction), so that float rotations round exactly as OpenCV's non-fused code does.
#pragma once

#if defined(__GNUC__) || defined(__clang__)
#if defined(__x86_64__) || defined(__i386__)
#define QUADNAV_FP_BARRIER(v) __asm__("" : "+x"(v))
#elif defined(__aarch64__)
#define QUADNAV_FP_BARRIER(v) __asm__("" : "+w"(v))
#else
#define QUADNAV_FP_BARRIER(v) __asm__("" : "+r"(v))
#endif
#else
#define QUADNAV_FP_BARRIER(v) static_cast<void>(v)
#endif
