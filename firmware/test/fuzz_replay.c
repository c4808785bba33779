/* fuzz_replay -- runs the libFuzzer target (test/fuzz_decoder.c) once over each file given, with
 * any C compiler and no libFuzzer: to reproduce a finding, and for the tests that check that the
 * fuzzer's oracles catch planted time bugs (tests/firmware/test_fuzz_oracles.py).
 * Exit status 0 = no finding (a finding aborts). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int main(int argc, char **argv)
{
    static uint8_t buf[1 << 16];
    int i;
    for (i = 1; i < argc; i++) {
        FILE *f = fopen(argv[i], "rb");
        size_t n;
        if (!f) { fprintf(stderr, "fuzz_replay: cannot open %s\n", argv[i]); return 2; }
        n = fread(buf, 1, sizeof buf, f);
        fclose(f);
        LLVMFuzzerTestOneInput(buf, n);
    }
    printf("fuzz_replay: %d inputs, no finding\n", argc - 1);
    return 0;
}
