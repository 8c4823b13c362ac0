#!/bin/sh
# Cross-compile a model's self-test for a Cortex-M4F and run it on QEMU's mps2-an386 board,
# with its output over semihosting (docs/verification.md).
#   examples/cortex_m4/run_selftest.sh DIR NAME
# DIR holds NAME.c, NAME_integrators.c and NAME_selftest.c, generated with --real float (or
# double: the M4's FPU is single precision, so double runs in software, slower but exact).
# Needs gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm.  Exit status: the
# self-test's (0 all within tolerance, 1 a failure).
set -eu
dir=$1
name=$2
here=$(cd "$(dirname "$0")" && pwd)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cpu="-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16"
strict="-std=c99 -Wall -Wextra -Werror -pedantic -Wdouble-promotion -Wfloat-conversion"
for src in "$name" "${name}_integrators"; do
    arm-none-eabi-gcc $cpu $strict -O2 -I "$dir" -c "$dir/$src.c" -o "$out/$src.o"
done
arm-none-eabi-gcc $cpu $strict -O2 -I "$dir" -include "$here/board_print.h" \
    -c "$dir/${name}_selftest.c" -o "$out/${name}_selftest.o"
arm-none-eabi-gcc $cpu -O2 -c "$here/startup.c" -o "$out/startup.o"
arm-none-eabi-gcc $cpu "$out"/*.o -T "$here/mps2.ld" --specs=rdimon.specs -lm -o "$out/selftest.elf"
arm-none-eabi-size "$out/selftest.elf"
qemu-system-arm -M mps2-an386 -cpu cortex-m4 -nographic -semihosting-config enable=on,target=native \
    -kernel "$out/selftest.elf"
