/* The grid protocol v1 (docs/robots.md), with no I/O: a byte-at-a-time parser and the
 * robot's rules. `gateway.drivers.GridStreamDecoder` and `GridRobot` are the reference:
 * this file must answer every byte stream exactly as they do, so it also builds for the
 * host (make host) to be tested against them. */
#ifndef GRID_H
#define GRID_H

#include <stdint.h>

#define GRID_MAGIC 0xC1
#define GRID_START 0x01
#define GRID_MOVE 0x02
#define GRID_RESUME 0x03
#define GRID_STARTED 0x81
#define GRID_DONE 0x82
#define GRID_HELLO 0x83
#define GRID_NO_ID 0xFF
#define GRID_MAX_MESSAGE 10 /* START and RESUME: magic, type, 7 body bytes, check */
#define GRID_ROLES 3        /* catcher, escapee, chain */

typedef struct {
    uint8_t type, id, role, heading;
    uint16_t x, y, seq;
    int8_t dx, dy;
} grid_message;

/* Bytes kept until they make a message; on a bad one, skip its first byte and look again,
 * as the reference decoder does (so a C1 inside garbage can start the next message). */
typedef struct {
    uint8_t buf[GRID_MAX_MESSAGE];
    uint8_t len;
    uint16_t dropped; /* bytes skipped */
} grid_parser;

typedef struct {
    uint8_t id, role, heading, started, has_last_seq;
    uint16_t x, y, last_seq;
} grid_robot;

/* What the robot must do with a message: nothing, answer at once, or move and then answer. */
typedef enum { GRID_IGNORE, GRID_ANSWER, GRID_MOVE_THEN_ANSWER } grid_action;

void grid_parser_init(grid_parser *p);
/* Add one byte; then call grid_next until it returns 0 (one byte can complete several). */
void grid_feed(grid_parser *p, uint8_t byte);
uint8_t grid_next(grid_parser *p, grid_message *out);

void grid_robot_boot(grid_robot *r, grid_message *hello); /* keeps the id, forgets the rest */
grid_action grid_handle(grid_robot *r, const grid_message *in, grid_message *reply);

/* The heading (0..7, counter-clockwise from +x in 45-degree steps) of a one-cell move
 * (dx, dy); 0 for (0, 0). The one table of headings: the motion code turns by it too. */
uint8_t grid_heading_of(int8_t dx, int8_t dy);

/* The bytes of `m` into out (at least GRID_MAX_MESSAGE); returns their count. */
uint8_t grid_encode(const grid_message *m, uint8_t *out);

#endif
