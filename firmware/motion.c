/* Closed-loop motion on the two position encoders.
 *
 * A move is two segments, a spin and a drive, each a pulse count for both wheels. A PID
 * controller on the count difference keeps the wheels together, the duty ramps up from the
 * start and down towards the target, and a wheel stops on its count. What the encoders
 * counted beyond or short of a target (the wheels coast a little) is carried to the next
 * segment, so the error of a game's many moves does not add up. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "board.h"
#include "grid.h"
#include "motion.h"

#define RAMP_PER_TICK 6   /* duty gained each 5 ms from the start */
#define DECEL_PER_COUNT 9 /* duty allowed per count still to go */
#define KP 6
#define KI 1
#define KD 3
#define QUIET_TICKS 10        /* 50 ms without a pulse: the wheels are still */
/* After a spin, 100 ms: the drive that follows reverses one wheel, and a count the wheel
 * still makes coasting the spin's way would be taken for the drive's (a single-channel
 * encoder has no direction), a degree of heading lost each move. */
#define SPIN_QUIET_TICKS 20
#define SEGMENT_TICKS 800     /* 4 s: a stalled wheel ends the segment anyway */
#define STEP_MDEG 45000L
#define DIAGONAL_PER_10K 14142L

static volatile uint16_t left_count, right_count;

ISR(INT4_vect) { left_count++; }
ISR(INT5_vect) { right_count++; }

static calibration cal;
static int32_t heading_err_mdeg; /* the robot's heading minus the heading it believes */
static int32_t travel_err_um;    /* distance driven minus distance asked, so far */

typedef enum { IDLE, SPIN, DRIVE } phase;
static phase now_phase = IDLE;
static int8_t spin_sign, drive_cells_diag;
static int32_t asked; /* this segment's nominal rotation (mdeg) or travel (um) */
static uint8_t dirs;
static uint16_t target, ticks, last_l, last_r, quiet;
static int16_t integral, last_err;
/* Each wheel's coast after its motor is cut, in counts x4 (a running mean of what the
 * encoders counted after the cut): the motor is cut that much before the target. */
static uint8_t coast4_l = 4, coast4_r = 4;
static uint16_t cut_l, cut_r;
static uint8_t cut_flags;

static uint16_t counts_l(void) {
    cli();
    uint16_t n = left_count;
    sei();
    return n;
}

static uint16_t counts_r(void) {
    cli();
    uint16_t n = right_count;
    sei();
    return n;
}

static void motors(uint8_t pattern, uint8_t duty_l, uint8_t duty_r) {
    MOTOR_PORT = (uint8_t)((MOTOR_PORT & ~MOTOR_MASK) | pattern);
    PWM_LEFT = duty_l;
    PWM_RIGHT = duty_r;
}

void motion_init(const calibration *c) {
    cal = *c;
    MOTOR_DDR |= MOTOR_MASK;
    motors(0, 0, 0);
    PWM_DDR |= PWM_PINS;
    TCCR5A = (1 << COM5A1) | (1 << COM5B1) | (1 << WGM50); /* 8-bit fast PWM, non-inverted */
    TCCR5B = (1 << WGM52) | (1 << CS51) | (1 << CS50);     /* clk/64: 900 Hz */
    ENCODER_DDR &= (uint8_t)~ENCODER_PINS;
    ENCODER_PORT |= ENCODER_PINS;                  /* pull-ups, as the encoder boards expect */
    /* Every edge of INT4 and INT5, rising and falling: two counts a pulse, half the
     * quantisation of counting falling edges alone (the phase at which a segment starts
     * is unknown, so each segment's count is off by up to one count). */
    EICRB = (1 << ISC40) | (1 << ISC50);
    EIFR = (1 << INTF4) | (1 << INTF5);
    EIMSK |= (1 << INT4) | (1 << INT5);
}

static uint16_t pulses_for(int32_t amount, uint16_t per_pulse) {
    if (amount <= 0) return 0;
    return (uint16_t)((amount + per_pulse / 2) / per_pulse);
}

static void begin_segment(uint8_t pattern, uint16_t pulses) {
    dirs = pattern;
    target = pulses;
    ticks = quiet = 0;
    integral = last_err = 0;
    cli();
    left_count = right_count = 0;
    sei();
    last_l = last_r = 0;
    cut_flags = 0;
    motors(pulses ? pattern : 0, 0, 0);
}

static void begin_drive(void) {
    int32_t nominal = drive_cells_diag ? (int32_t)cal.cell_um * DIAGONAL_PER_10K / 10000
                                       : (int32_t)cal.cell_um;
    asked = nominal;
    now_phase = DRIVE;
    begin_segment(DRIVE_FORWARD, pulses_for(nominal - travel_err_um, cal.pulse_um / 2));
}

void motion_begin(uint8_t heading, int8_t dx, int8_t dy) {
    if (!dx && !dy) return;
    uint8_t to = grid_heading_of(dx, dy);
    int8_t steps = (int8_t)((to - heading) & 7);
    if (steps > 4) steps = (int8_t)(steps - 8); /* a half turn goes left, as the gateway's */
    drive_cells_diag = (int8_t)(dx && dy);
    asked = steps * STEP_MDEG;
    int32_t want = asked - heading_err_mdeg; /* signed: positive is counter-clockwise */
    spin_sign = want >= 0 ? 1 : -1;
    now_phase = SPIN;
    begin_segment(spin_sign > 0 ? SPIN_LEFT : SPIN_RIGHT,
                  pulses_for(want * spin_sign, cal.spin_mdeg / 2));
}

uint8_t motion_busy(void) { return now_phase != IDLE; }

static uint8_t clamp_duty(int16_t d) { return d < 0 ? 0 : d > 255 ? 255 : (uint8_t)d; }

static uint8_t learned(uint8_t coast4, uint16_t counted) {
    if (counted > 8) counted = 8; /* a stall or a push: not a coast */
    return (uint8_t)((3 * coast4 + 4 * counted + 2) / 4);
}

/* One PID step; returns 1 when the segment is over. */
static uint8_t segment_tick(void) {
    uint16_t l = counts_l(), r = counts_r();
    quiet = (l == last_l && r == last_r) ? (uint16_t)(quiet + 1) : 0;
    last_l = l;
    last_r = r;
    ticks++;
    if (!(cut_flags & 1) && (uint16_t)(l + coast4_l / 4) >= target) {
        cut_flags |= 1;
        cut_l = l;
    }
    if (!(cut_flags & 2) && (uint16_t)(r + coast4_r / 4) >= target) {
        cut_flags |= 2;
        cut_r = r;
    }
    uint8_t left_done = cut_flags & 1, right_done = cut_flags & 2;
    uint16_t still = now_phase == SPIN ? SPIN_QUIET_TICKS : QUIET_TICKS;
    if ((left_done && right_done && quiet >= still) || ticks > SEGMENT_TICKS) {
        motors(0, 0, 0);
        if (target) {
            coast4_l = learned(coast4_l, (uint16_t)(l - cut_l));
            coast4_r = learned(coast4_r, (uint16_t)(r - cut_r));
        }
        return 1;
    }
    uint16_t progress = (uint16_t)((l + r) / 2);
    int16_t remaining = (int16_t)(target - progress);
    int16_t duty = (int16_t)(cal.duty_min + RAMP_PER_TICK * (int16_t)(ticks < 60 ? ticks : 60));
    int16_t near = (int16_t)(cal.duty_min + DECEL_PER_COUNT * (remaining > 0 ? remaining : 0));
    if (duty > near) duty = near;
    if (duty > cal.duty_max) duty = cal.duty_max;
    int16_t err = (int16_t)(l - r); /* left ahead: slow it, speed the right */
    integral = (int16_t)(integral + err);
    if (integral > 64) integral = 64;
    if (integral < -64) integral = -64;
    int16_t corr = (int16_t)(KP * err + KI * integral + KD * (err - last_err));
    last_err = err;
    uint8_t pattern = dirs;
    if (left_done) pattern &= (uint8_t)~(LEFT_BACK | LEFT_FORWARD);
    if (right_done) pattern &= (uint8_t)~(RIGHT_BACK | RIGHT_FORWARD);
    motors(pattern, left_done ? 0 : clamp_duty((int16_t)(duty - corr)),
           right_done ? 0 : clamp_duty((int16_t)(duty + corr)));
    return 0;
}

uint8_t motion_tick(void) {
    if (now_phase == IDLE) return 1;
    if (!segment_tick()) return 0;
    /* Each count of one wheel turns the robot by a quarter of a pulse's spin (both wheels,
     * rising and falling edges): in a spin they add up, in a drive their difference does. */
    int32_t l = counts_l(), r = counts_r(), pulses = (l + r) / 2;
    if (now_phase == SPIN) {
        heading_err_mdeg += spin_sign * (l + r) * (cal.spin_mdeg / 4) - asked;
        begin_drive();
        return 0;
    }
    travel_err_um += pulses * (cal.pulse_um / 2) - asked;
    heading_err_mdeg += (r - l) * (cal.spin_mdeg / 4);
    now_phase = IDLE;
    return 1;
}
