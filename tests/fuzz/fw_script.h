/* The event codes of fuzz_fw's input script (tag byte % 8), shared by the
 * harness (tests/fuzz/fuzz_fw.c, which documents each) and the seed
 * generator (tests/fuzz/gen_fw_seeds.c). */
#ifndef BALLCAL_FW_SCRIPT_H
#define BALLCAL_FW_SCRIPT_H
enum fw_script_op { RAW, FRAME, UPLOAD, EDGE, FAULT, CUT, IDLE, PAUSE };
#endif
