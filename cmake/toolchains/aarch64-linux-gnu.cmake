# Cross-compile quadnav for AArch64 Linux (Jetson Nano: Cortex-A57; Orin: Cortex-A78AE).
#
#   cmake -S . -B build-aarch64 -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/aarch64-linux-gnu.cmake \
#         -DQUADNAV_SYSROOT=/path/to/arm64-rootfs [-DQUADNAV_AARCH64_CPU=cortex-a57]
#
# QUADNAV_SYSROOT is a copy of the target's root file system (the Jetson's own, or a Debian arm64
# root made with mmdebstrap; see scripts/make-sysroot) holding Eigen and OpenCV core/features2d.
# Tests run under qemu-aarch64 through CMAKE_CROSSCOMPILING_EMULATOR when it is installed.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)

set(QUADNAV_SYSROOT "$ENV{QUADNAV_SYSROOT}" CACHE PATH "AArch64 root file system")
set(QUADNAV_AARCH64_CPU "cortex-a57" CACHE STRING "-mcpu for the target (empty: generic armv8-a)")

set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
if(QUADNAV_AARCH64_CPU)
  set(CMAKE_CXX_FLAGS_INIT "-mcpu=${QUADNAV_AARCH64_CPU}")
endif()

if(QUADNAV_SYSROOT)
  set(CMAKE_SYSROOT "${QUADNAV_SYSROOT}")
  set(CMAKE_FIND_ROOT_PATH "${QUADNAV_SYSROOT}")
  set(_qn_libdir "${QUADNAV_SYSROOT}/usr/lib/aarch64-linux-gnu")
  # A root made without maintainer scripts lacks the BLAS/LAPACK alternatives' links that
  # libopencv_core needs at link time; point the linker at their real folders.
  set(CMAKE_EXE_LINKER_FLAGS_INIT
      "-Wl,-rpath-link,${_qn_libdir} -Wl,-rpath-link,${_qn_libdir}/blas -Wl,-rpath-link,${_qn_libdir}/lapack")
  set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64;-L;${QUADNAV_SYSROOT};-E;LD_LIBRARY_PATH=${_qn_libdir}/blas:${_qn_libdir}/lapack)
else()
  set(CMAKE_FIND_ROOT_PATH /usr/aarch64-linux-gnu)
  set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64;-L;/usr/aarch64-linux-gnu)
endif()

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
