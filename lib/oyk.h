/*
 * oyk.h — the public API of liboyk, the library behind the oyk-* tools:
 * the umbrella over its four layers, each a folder of lib/ with its own
 * header, each depending only on those below it (as MuJoCo's engine, user
 * and render, or SQLite's os, pager and btree):
 *
 *   base/base.h      buffers, rng, clocks, ids, JSON Lines, options
 *   core/core.h      genome, variation, brain, MJCF, sim, eval, pool, World
 *   record/record.h  the SQLite record, evolution, sourcing, exports
 *   site/site.h      hub, children, keys, embedding, REST, the server
 *
 * Each layer header is the specification of its layer: each section is
 * one module (one .c in that folder). A tool includes this header; a
 * module includes its own layer's.
 */
#ifndef OYK_H
#define OYK_H

#include "base/base.h"
#include "core/core.h"
#include "record/record.h"
#include "site/site.h"

#endif /* OYK_H */
