/* read_rtpack.c - the smallest program using the installed reader: opens
 * (maps and validates) an .rtpack file, prints its frame count and the
 * node count of its first hierarchy, decodes the last frame.
 *   cc read_rtpack.c $(pkg-config --cflags --libs rtpack)
 * or find_package(rtpack) + target_link_libraries(... rtpack::format). */
#include <rtpack.h>

#include <stdio.h>
#include <stdlib.h>

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: read_rtpack FILE.rtpack\n");
        return 1;
    }
    rtp_pack *p;
    rtp_error err = {0};
    if (rtp_pack_open(argv[1], &p, &err) != RTP_OK) {
        fprintf(stderr, "read_rtpack: %s\n", err.message);
        return rtp_status_exit_code(err.code);
    }
    const rtp_meta *m = rtp_pack_meta(p);
    printf("frames: %u\n", m->frame_count);
    if (rtp_pack_hierarchy_count(p) > 0) printf("hierarchy 0 nodes: %u\n", rtp_pack_hierarchy(p, 0).rec->node_count);
    float *pos = malloc((size_t)m->vertex_count * 12 + 12);
    int rc = pos && rtp_pack_decode_frame(p, m->frame_count - 1, pos, &err) == RTP_OK ? 0 : 4;
    if (rc) fprintf(stderr, "read_rtpack: %s\n", err.message);
    free(pos);
    rtp_pack_close(p);
    return rc;
}
