/* rtp_jsmesh.h - reader for JavaScript / JSON mesh modules (the npm "bunny"
 * shape). import.c dispatches ".js" and ".json" here. The reader follows the
 * conventions of rtp_import.h (appends to an initialised scene, never
 * prints, err names file and line).
 */
#ifndef RTP_JSMESH_H
#define RTP_JSMESH_H

#include "rtp_scene.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A module of exactly two assignments, in either order, each optionally
 * followed by ';':
 *     exports.positions = [[x, y, z], ...]
 *     exports.cells = [[a, b, c], ...]
 * (`module.exports.` works as a prefix too), or the same two arrays as the
 * members of one object: a JSON file {"positions": [...], "cells": [...]}
 * or `module.exports = {positions: [...], cells: [...]}`. Whitespace and //
 * and block comments may appear between tokens; anything else is an RTP_ERR_INVALID
 * "path:LINE: ..." error. Numbers use JSON's syntax (no hex, no NaN or
 * Infinity); positions must be finite as floats; cells hold plain decimal
 * integers below the position count, at least 3 per cell (polygons are
 * triangulated as fans from their first corner). One frame, one static
 * object named after the file stem, or after the folder for "index.js"
 * (".../bunny-npm/index.js" -> "bunny-npm"). */
rtp_status rtp_import_jsmesh(const char *path, const rtp_import_options *opt,
                             rtp_scene *scene, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
