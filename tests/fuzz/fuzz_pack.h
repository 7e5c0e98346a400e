/* fuzz_pack.h - what the two fuzz targets share: the aligned copy the reader
 * needs (rtp_pack_open_memory wants 64-byte aligned memory), the re-sealing
 * of checksums that lets mutations past the gate, and the sweep of every
 * accessor a player uses on an opened file. */
#ifndef RTP_FUZZ_PACK_H
#define RTP_FUZZ_PACK_H

#include "rtpack.h"

#include <stddef.h>
#include <stdint.h>

/* A 64-byte aligned copy of data (zero-padded to the next 64 bytes, plus
 * 64); free with free(). NULL when out of memory. */
uint8_t *fuzz_aligned_copy(const uint8_t *data, size_t size);

/* Makes a (mutated) file's checksums match its bytes, as a hostile writer
 * would: header.file_size set to size, then every section the directory
 * lists whose range lies inside the buffer gets the XXH3-64 of its stored
 * bytes, then the directory's checksum, then the header's (bytes 0..55).
 * Entries out of range are left alone (the reader refuses them before it
 * hashes anything). Buffers under 64 bytes are not touched. */
void fuzz_reseal(uint8_t *buf, size_t size);

/* Every accessor of an opened pack: all frames decoded (sequentially, then
 * a few seeks backwards), stored normals, every hierarchy's nodes and
 * triangles touched, cameras, topology frames, object names. */
void fuzz_sweep(rtp_pack *p);

/* Folds a value into a volatile sink so the reads are not optimised away. */
void fuzz_sink(uint32_t v);
uint32_t fuzz_fbits(float x);

#endif
