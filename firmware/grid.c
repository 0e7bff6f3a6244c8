/* The grid protocol v1: parser and rules, pure C with no I/O (see grid.h). */
#include "grid.h"

static const int8_t HEADING_DX[8] = {1, 1, 0, -1, -1, -1, 0, 1};
static const int8_t HEADING_DY[8] = {0, 1, 1, 1, 0, -1, -1, -1};

/* Body size of a known type, 0 for an unknown one. */
static uint8_t body_size(uint8_t type) {
    switch (type) {
    case GRID_START:
    case GRID_RESUME:
    case GRID_DONE:
        return 7;
    case GRID_MOVE:
    case GRID_STARTED:
        return 5;
    case GRID_HELLO:
        return 1;
    default:
        return 0;
    }
}

static uint8_t check_of(const uint8_t *typed, uint8_t n) {
    uint8_t sum = 0;
    for (uint8_t i = 0; i < n; i++) sum += typed[i];
    return (uint8_t)(0xFF - sum);
}

static uint16_t u16(const uint8_t *b) { return (uint16_t)((b[0] << 8) | b[1]); }

void grid_parser_init(grid_parser *p) {
    p->len = 0;
    p->dropped = 0;
}

void grid_feed(grid_parser *p, uint8_t byte) {
    if (p->len == GRID_MAX_MESSAGE) { /* cannot happen: grid_next always empties a full buffer */
        p->len--;
        p->dropped++;
    }
    p->buf[p->len++] = byte;
}

static void skip_one(grid_parser *p) {
    for (uint8_t i = 1; i < p->len; i++) p->buf[i - 1] = p->buf[i];
    p->len--;
    p->dropped++;
}

/* The message in buf (size bytes, check byte right), or 0 when its fields are out of range. */
static uint8_t decode(const uint8_t *b, grid_message *m) {
    const uint8_t *body = b + 2;
    m->type = b[1];
    m->id = body[0];
    switch (m->type) {
    case GRID_START:
    case GRID_RESUME:
        m->x = u16(body + 1);
        m->y = u16(body + 3);
        m->role = body[5];
        m->heading = body[6];
        return m->role < GRID_ROLES && m->heading < 8;
    case GRID_MOVE:
        m->seq = u16(body + 1);
        m->dx = (int8_t)body[3];
        m->dy = (int8_t)body[4];
        return m->dx >= -1 && m->dx <= 1 && m->dy >= -1 && m->dy <= 1;
    case GRID_STARTED:
        m->x = u16(body + 1);
        m->y = u16(body + 3);
        return 1;
    case GRID_DONE:
        m->seq = u16(body + 1);
        m->x = u16(body + 3);
        m->y = u16(body + 5);
        return 1;
    default: /* HELLO */
        return 1;
    }
}

uint8_t grid_next(grid_parser *p, grid_message *out) {
    while (p->len > 0) {
        if (p->buf[0] != GRID_MAGIC || (p->len > 1 && body_size(p->buf[1]) == 0)) {
            skip_one(p);
            continue;
        }
        if (p->len < 2) return 0;
        uint8_t size = (uint8_t)(body_size(p->buf[1]) + 3);
        if (p->len < size) return 0;
        if (check_of(p->buf + 1, (uint8_t)(size - 2)) != p->buf[size - 1] || !decode(p->buf, out)) {
            skip_one(p);
            continue;
        }
        for (uint8_t i = size; i < p->len; i++) p->buf[i - size] = p->buf[i];
        p->len = (uint8_t)(p->len - size);
        return 1;
    }
    return 0;
}

void grid_robot_boot(grid_robot *r, grid_message *hello) {
    r->started = 0;
    r->has_last_seq = 0;
    hello->type = GRID_HELLO;
    hello->id = r->id;
}

/* A coordinate after a step, kept within a u16 as the reference does. */
static uint16_t stepped(uint16_t v, int8_t d) {
    if (d < 0 && v == 0) return 0;
    if (d > 0 && v == 0xFFFF) return 0xFFFF;
    return (uint16_t)(v + d);
}

uint8_t grid_heading_of(int8_t dx, int8_t dy) {
    for (uint8_t h = 0; h < 8; h++)
        if (HEADING_DX[h] == dx && HEADING_DY[h] == dy) return h;
    return 0;
}

grid_action grid_handle(grid_robot *r, const grid_message *in, grid_message *reply) {
    if (in->type == GRID_START || in->type == GRID_RESUME) {
        if (!(in->type == GRID_RESUME && r->started)) { /* a started robot stays where it is */
            r->x = in->x;
            r->y = in->y;
            r->heading = in->heading;
        }
        r->id = in->id;
        r->role = in->role;
        r->started = 1;
        r->has_last_seq = 0;
        reply->type = GRID_STARTED;
        reply->id = r->id;
        reply->x = r->x;
        reply->y = r->y;
        return GRID_ANSWER;
    }
    if (in->type != GRID_MOVE) return GRID_IGNORE;
    if (!r->started) {
        reply->type = GRID_HELLO; /* "I need my start first", whatever id it was for */
        reply->id = r->id;
        return GRID_ANSWER;
    }
    if (in->id != r->id) return GRID_IGNORE;
    grid_action action = GRID_ANSWER; /* a repeated seq: its DONE was lost, do not move again */
    if (!(r->has_last_seq && r->last_seq == in->seq)) {
        r->x = stepped(r->x, in->dx);
        r->y = stepped(r->y, in->dy);
        if (in->dx || in->dy) r->heading = grid_heading_of(in->dx, in->dy);
        r->last_seq = in->seq;
        r->has_last_seq = 1;
        action = GRID_MOVE_THEN_ANSWER;
    }
    reply->type = GRID_DONE;
    reply->id = r->id;
    reply->seq = in->seq;
    reply->x = r->x;
    reply->y = r->y;
    return action;
}

static uint8_t put16(uint8_t *b, uint16_t v) {
    b[0] = (uint8_t)(v >> 8);
    b[1] = (uint8_t)v;
    return 2;
}

uint8_t grid_encode(const grid_message *m, uint8_t *out) {
    uint8_t n = 0;
    out[n++] = GRID_MAGIC;
    out[n++] = m->type;
    out[n++] = m->id;
    switch (m->type) {
    case GRID_START:
    case GRID_RESUME:
        n += put16(out + n, m->x);
        n += put16(out + n, m->y);
        out[n++] = m->role;
        out[n++] = m->heading;
        break;
    case GRID_MOVE:
        n += put16(out + n, m->seq);
        out[n++] = (uint8_t)m->dx;
        out[n++] = (uint8_t)m->dy;
        break;
    case GRID_STARTED:
        n += put16(out + n, m->x);
        n += put16(out + n, m->y);
        break;
    case GRID_DONE:
        n += put16(out + n, m->seq);
        n += put16(out + n, m->x);
        n += put16(out + n, m->y);
        break;
    default: /* HELLO: the id alone */
        break;
    }
    out[n] = check_of(out + 1, (uint8_t)(n - 1));
    return (uint8_t)(n + 1);
}
