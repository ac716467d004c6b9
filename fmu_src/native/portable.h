/* What the native binaries need from their C library, made the same on every platform the
 * FMUs ship for. Hand-written; the FMI bindings include it before anything else.
 *
 * Linux x86-64, glibc: at most glibc 2.17. glibc 2.23, 2.29 and 2.35 gave some libm
 * functions a new symbol version (pow, exp, exp2, log, log2 at GLIBC_2.29, lgamma at 2.23,
 * hypot at 2.35), and a binary linked against a newer glibc references that version, so it
 * does not load on an older one. Every later glibc still exports the original versions
 * (GLIBC_2.2.5, the x86-64 baseline); they add the SVID error handling (errno, matherr,
 * which the FMUs do not read) around the computation (docs/using-the-fmus.md has the
 * measured comparison). The directives bind this translation unit's references to those
 * versions; a function the generated model does not call gets no reference.
 *
 * Windows, mingw-w64: printf and strtod are mingw's C99 ones, not msvcrt's (which writes
 * three exponent digits, 1e+005), so the messages are the Linux binary's, word for word. */
#ifndef PORTABLE_H
#define PORTABLE_H

#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1
#endif

#include <math.h>                /* defines __GLIBC__ on glibc */

#if defined(__GLIBC__) && defined(__x86_64__) && defined(__ELF__)
__asm__(".symver pow,pow@GLIBC_2.2.5");
__asm__(".symver exp,exp@GLIBC_2.2.5");
__asm__(".symver exp2,exp2@GLIBC_2.2.5");
__asm__(".symver log,log@GLIBC_2.2.5");
__asm__(".symver log2,log2@GLIBC_2.2.5");
__asm__(".symver lgamma,lgamma@GLIBC_2.2.5");
__asm__(".symver hypot,hypot@GLIBC_2.2.5");
#endif
#endif
