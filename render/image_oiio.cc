// image_oiio.cc - the C++ shim around OpenImageIO, built as a loadable module
// (librtpack_oiio.so) that render/image.c opens on the first image read or
// write. OpenImageIO drags in some 250 shared libraries whose loading costs
// ~200 ms; a player that maps a file and traces must not pay that before its
// first ray. No C++ type crosses the C interface; every exception stops here.
#include "rtp_render.h"
#include "rtp_file.h"

#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

static bool ends_with(const std::string &s, const char *suffix)
{
    size_t n = std::strlen(suffix);
    if (s.size() < n) return false;
    for (size_t i = 0; i < n; i++)
        if (std::tolower((unsigned char)s[s.size() - n + i]) != suffix[i]) return false;
    return true;
}

extern "C" __attribute__((visibility("default"))) rtp_status rtp_oiio_write(const char *path, const rtp_image *img, rtp_error *err)
{
    try {
        std::string p(path);
        auto out = OIIO::ImageOutput::create(p);
        if (!out) return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: no image writer for this extension", path);
        const bool exr = ends_with(p, ".exr");
        const int w = (int)img->width, h = (int)img->height;
        const size_t n = (size_t)w * h;
        OIIO::ImageSpec spec;
        std::vector<float> pixels;
        if (exr) {
            // Scene data next to the colour: Z, N.xyz, and the primitive id
            // (as float, exact below 2^24; -1 for a miss).
            spec = OIIO::ImageSpec(w, h, 8, OIIO::TypeDesc::FLOAT);
            spec.channelnames = {"R", "G", "B", "Z", "N.X", "N.Y", "N.Z", "id"};
            spec.z_channel = 3;
            pixels.resize(n * 8);
            for (size_t i = 0; i < n; i++) {
                float *d = &pixels[i * 8];
                std::memcpy(d, img->rgb + i * 3, 12);
                d[3] = img->depth[i];
                std::memcpy(d + 4, img->normal + i * 3, 12);
                d[7] = img->prim[i] == RTP_NO_HIT ? -1.0f : (float)img->prim[i];
            }
        } else {
            spec = OIIO::ImageSpec(w, h, 3, OIIO::TypeDesc::UINT8);
            pixels.assign(img->rgb, img->rgb + n * 3);
        }
        char tmp[4200];
        rtp_temp_path_for(path, tmp, sizeof tmp);
        if (!out->open(tmp, spec)) {
            std::string e = out->geterror();
            std::remove(tmp);
            return rtp_fail(err, RTP_ERR_IO, "%s: cannot write: %s", path, e.c_str());
        }
        bool ok = out->write_image(OIIO::TypeDesc::FLOAT, pixels.data());
        ok = out->close() && ok;
        if (!ok) {
            std::string e = out->geterror();
            std::remove(tmp);
            return rtp_fail(err, RTP_ERR_IO, "%s: write failed: %s", path, e.c_str());
        }
        return rtp_rename_into_place(tmp, path, err);
    } catch (const std::exception &e) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: %s", path, e.what());
    } catch (...) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: unknown error writing image", path);
    }
}

extern "C" __attribute__((visibility("default"))) rtp_status rtp_oiio_read(const char *path, rtp_image *img, rtp_error *err)
{
    std::memset(img, 0, sizeof *img);
    try {
        auto in = OIIO::ImageInput::open(path);
        if (!in) return rtp_fail(err, RTP_ERR_IO, "%s: cannot read image: %s", path, OIIO::geterror().c_str());
        const OIIO::ImageSpec &spec = in->spec();
        if (spec.nchannels < 3) return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: fewer than 3 channels", path);
        size_t n = (size_t)spec.width * spec.height;
        float *rgb = (float *)rtp_big_alloc(n * 3 * sizeof(float) + 1); /* rtp_image_free's */
        if (!rgb) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
        if (!in->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, rgb)) {
            rtp_big_free(rgb);
            return rtp_fail(err, RTP_ERR_IO, "%s: %s", path, in->geterror().c_str());
        }
        img->width = (uint32_t)spec.width;
        img->height = (uint32_t)spec.height;
        img->rgb = rgb;
        return RTP_OK;
    } catch (const std::exception &e) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: %s", path, e.what());
    }
}

