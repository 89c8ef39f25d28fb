/* quad3dof harness: one ATmega2560 at 16 MHz on libsimavr.
 *
 *   harness pil FIRMWARE.elf            the PIL frame loop, driven over pipes (run --impl pil)
 *   harness fil FIRMWARE.elf ADDR:LEN.. the Arduino sketch, paced by the chip's clock (run --impl fil)
 *   harness pty FIRMWARE.elf            the firmware's UART0 on a new pseudo-terminal (quad3dof emulate --pty)
 *
 * simavr prints on stdout, so the protocol's stdout is moved to a private fd first.  Every answer starts with a status byte: 0 ok, 1 no answer within the cycle budget (10 s of
 * chip time), 2 the firmware stopped or crashed.
 *
 * pil: on start the chip runs until the firmware sent its one "ready" byte:  status ready(1) cycles(8)
 *   then per request on stdin  m(1) n(1) m bytes: the m bytes go in over UART0, the chip runs until it
 *   sent n bytes:  status n bytes cycles(8), cycles between the firmware's writes of 1 and 2 to GPIOR0.
 * fil: on start the chip runs until the sketch writes 2 to GPIOR0 (the end of its ESC starter):
 *     status tick_cycle(8) now(8)     tick_cycle: when the last tick's ISR wrote 1 to GPIOR0
 *   then requests on stdin:
 *     'U' at(8) n(1) n bytes   the bytes go into UART1's receiver at chip cycle `at` (no answer)
 *     'R' until(8)             run to cycle `until`:  status busy(8) step(8) ticks(4) dump
 *   busy: the cycles the CPU was awake since the last 'R'; step: the longest GPIOR0 3 -> 4 interval in
 *   it; ticks: the GPIOR0 = 1 marks in it; dump: the LEN bytes at each data address ADDR, in order.
 * pty: prints the pty's path on stdout and moves bytes between it and UART0 until SIGINT, SIGTERM or
 *   its parent's exit; the chip's time runs at full speed while bytes move, and slows to one slice
 *   (0.32 ms of chip time) per 20 ms wait on the pty while the line is idle.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <termios.h>
#include <unistd.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_io.h"
#include "avr_uart.h"
#include "avr_extint.h"

#define F_CPU_HZ 16000000
#define GPIOR0_ADDR 0x3E              /* GPIOR0: I/O 0x1E, data space 0x3E (ATmega2560 datasheet) */
#define CYCLE_BUDGET 160000000ULL     /* 10 s at 16 MHz without an answer: the firmware is stuck */
#define MAX_DUMP 32                 /* ADDR:LEN arguments */
#define MAX_DUMP_LEN 64             /* bytes of one ADDR:LEN */
#define DATA_SPACE_END 0x2200       /* ATmega2560: registers, I/O and 8 KiB SRAM from 0x200 */
#define MAX_PENDING 16              /* UART packets scheduled and not yet injected */
#define PTY_BURST 16                /* bytes into the 64-byte receive FIFO per slice */
#define CYCLES_PER_BYTE_1MBAUD 160  /* 10 bits at 1 Mbaud, 16 MHz */
#define PTY_SLICE_CYCLES (PTY_BURST * CYCLES_PER_BYTE_1MBAUD * 2)  /* twice the burst's time on the wire */
#define PTY_QUIET_SLICES 200        /* slices without a byte before the emulator waits on the pty */
#define PTY_WAIT_MS 20              /* that wait [ms]: the chip then runs one slice per wait */

static uint8_t out_buf[512];
static unsigned out_count;
static avr_cycle_count_t mark_start, mark_cycles, tick_cycle, step_start, step_max;
static uint32_t ticks;
static int starter_done;

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    if (out_count < sizeof out_buf) out_buf[out_count++] = (uint8_t)value;
}

static void marker(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    int fil = param != NULL;
    avr->data[addr] = v;
    if (!fil) {  /* the PIL firmware: 1, 2 around the step */
        if (v == 1) mark_start = avr->cycle;
        else if (v == 2) mark_cycles = avr->cycle - mark_start;
        return;
    }
    if (v == 1) { tick_cycle = avr->cycle; ticks++; }
    else if (v == 2) starter_done = 1;
    else if (v == 3) step_start = avr->cycle;
    else if (v == 4 && avr->cycle - step_start > step_max) step_max = avr->cycle - step_start;
}

static void nosleep(struct avr_t *avr, avr_cycle_count_t how_long) { (void)avr; (void)how_long; }

static int full_read(int fd, uint8_t *b, size_t n)
{
    while (n) { ssize_t r = read(fd, b, n); if (r <= 0) return -1; b += r; n -= (size_t)r; }
    return 0;
}

static void full_write(int fd, const uint8_t *b, size_t n)
{
    while (n) { ssize_t r = write(fd, b, n); if (r <= 0) exit(3); b += r; n -= (size_t)r; }
}

static avr_t *make_chip(const char *elf, char uart)
{
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) { fprintf(stderr, "cannot read %s\n", elf); exit(2); }
    avr_t *avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) { fprintf(stderr, "simavr has no atmega2560\n"); exit(2); }
    avr_init(avr);
    fw.frequency = F_CPU_HZ;
    avr_load_firmware(avr, &fw);
    avr->frequency = F_CPU_HZ;
    avr->sleep = nosleep;  /* chip time, not wall time: a sleeping chip skips to its next event */
    /* simavr polls a low-level INTn pin every cycle while it is low, enabled or not (the ESC pins D2, D3
     * are INT4, INT5): the sketch enables no external interrupt, so the poll only costs time */
    for (uint8_t i = 0; i < EXTINT_COUNT; i++) avr_extint_set_strict_lvl_trig(avr, i, 0);
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(uart), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(uart), &flags);
    return avr;
}

/* ---- pil ---------------------------------------------------------------------------------- */

static void answer(int fd, avr_t *avr, unsigned n)
{
    uint8_t status = 0;
    avr_cycle_count_t t0 = avr->cycle;
    while (out_count < n) {
        int st = avr_run(avr);
        if (st == cpu_Done || st == cpu_Crashed) { status = 2; break; }
        if (avr->cycle - t0 > CYCLE_BUDGET) { status = 1; break; }
    }
    uint64_t cyc = (uint64_t)mark_cycles;
    full_write(fd, &status, 1);
    uint8_t pad[256] = {0};
    full_write(fd, status == 0 ? out_buf : pad, n);
    full_write(fd, (const uint8_t *)&cyc, 8);
    out_count = 0;
    mark_cycles = 0;
}

static int pil(avr_t *avr, int proto)
{
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, NULL);
    avr_irq_t *in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_register_io_write(avr, GPIOR0_ADDR, marker, NULL);
    answer(proto, avr, 1);  /* the ready byte */
    for (;;) {
        uint8_t hdr[2], frame[256];
        if (full_read(0, hdr, 2) != 0) break;
        if (hdr[0] && full_read(0, frame, hdr[0]) != 0) break;
        for (unsigned i = 0; i < hdr[0]; i++) avr_raise_irq(in, frame[i]);
        answer(proto, avr, hdr[1]);
    }
    return 0;
}

/* ---- fil ---------------------------------------------------------------------------------- */

typedef struct { uint8_t n, b[255]; int used; } packet_t;
static packet_t pending[MAX_PENDING];
static avr_irq_t *uart1_in;
static int run_done;

static avr_cycle_count_t inject(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr; (void)when;
    packet_t *p = param;
    for (unsigned i = 0; i < p->n; i++) avr_raise_irq(uart1_in, p->b[i]);  /* simavr paces them at the baud rate */
    p->used = 0;
    return 0;
}

static avr_cycle_count_t stop_run(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr; (void)when; (void)param;
    run_done = 1;
    return 0;
}

/* run until `until` (or the end marker when until == 0); the cycles spent awake go to *busy */
static uint8_t run_to(avr_t *avr, avr_cycle_count_t until, uint64_t *busy)
{
    avr_cycle_count_t t0 = avr->cycle;
    run_done = 0;
    if (until > avr->cycle) avr_cycle_timer_register(avr, until - avr->cycle, stop_run, NULL);
    else if (until) return 0;
    while (until ? !run_done : !starter_done) {
        int sleeping = avr->state == cpu_Sleeping;
        avr_cycle_count_t c0 = avr->cycle;
        int st = avr_run(avr);
        if (!sleeping) *busy += avr->cycle - c0;
        if (st == cpu_Done || st == cpu_Crashed) return 2;
        if (!until && avr->cycle - t0 > CYCLE_BUDGET) return 1;
    }
    return 0;
}

static int fil(avr_t *avr, int proto, int n_dump, uint16_t *addr, uint8_t *len)
{
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('1'), UART_IRQ_OUTPUT), uart_out, NULL);
    uart1_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('1'), UART_IRQ_INPUT);
    avr_register_io_write(avr, GPIOR0_ADDR, marker, (void *)1);
    uint64_t busy = 0;
    uint8_t status = run_to(avr, 0, &busy);
    uint64_t head[2] = {tick_cycle, avr->cycle};
    full_write(proto, &status, 1);
    full_write(proto, (const uint8_t *)head, sizeof head);
    for (;;) {
        uint8_t cmd;
        uint64_t at;
        if (full_read(0, &cmd, 1) != 0 || full_read(0, (uint8_t *)&at, 8) != 0) break;
        if (cmd == 'U') {
            packet_t *p = NULL;
            for (int i = 0; i < MAX_PENDING && !p; i++) if (!pending[i].used) p = &pending[i];
            if (!p) { fprintf(stderr, "more than %d UART packets scheduled at once\n", MAX_PENDING); return 2; }
            if (full_read(0, &p->n, 1) != 0) break;
            if (p->n && full_read(0, p->b, p->n) != 0) break;
            p->used = 1;
            avr_cycle_timer_register(avr, at > avr->cycle ? at - avr->cycle : 1, inject, p);
            continue;
        }
        if (cmd != 'R') { fprintf(stderr, "unknown request %d\n", cmd); return 2; }
        busy = 0;
        step_max = 0;
        ticks = 0;
        status = run_to(avr, at, &busy);
        uint64_t nums[2] = {busy, step_max};
        uint32_t t = ticks;
        uint8_t dump[MAX_DUMP * MAX_DUMP_LEN];
        unsigned k = 0;
        for (int i = 0; i < n_dump; i++)
            for (unsigned j = 0; j < len[i]; j++) dump[k++] = avr->data[addr[i] + j];
        full_write(proto, &status, 1);
        full_write(proto, (const uint8_t *)nums, sizeof nums);
        full_write(proto, (const uint8_t *)&t, 4);
        full_write(proto, dump, k);
        out_count = 0;  /* the sketch sends nothing on Serial1; anything it did is dropped */
    }
    return 0;
}

/* ---- pty ---------------------------------------------------------------------------------- */

static volatile sig_atomic_t stopping;
static void on_signal(int sig) { (void)sig; stopping = 1; }

static int pty(avr_t *avr, int proto)
{
    int master = posix_openpt(O_RDWR | O_NOCTTY);
    if (master < 0 || grantpt(master) != 0 || unlockpt(master) != 0) { perror("posix_openpt"); return 2; }
    const char *name = ptsname(master);
    int keep = open(name, O_RDWR | O_NOCTTY);  /* held open: the line stays up between clients */
    struct termios tio;
    if (keep < 0 || tcgetattr(keep, &tio) != 0) { perror(name); return 2; }
    cfmakeraw(&tio);
    tcsetattr(keep, TCSANOW, &tio);
    fcntl(master, F_SETFL, O_NONBLOCK);
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, NULL);
    avr_irq_t *in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    dprintf(proto, "%s\n", name);
    uint8_t inq[4096];
    size_t in_len = 0, in_done = 0;
    unsigned quiet = 0;  /* slices without a byte either way */
    while (!stopping) {
        struct pollfd pfd = {master, POLLIN, 0};
        int wait_ms = (in_done < in_len || quiet < PTY_QUIET_SLICES) ? 0 : PTY_WAIT_MS;
        if (in_done == in_len) in_len = in_done = 0;  /* all of it went in: the buffer starts over */
        if (poll(&pfd, 1, wait_ms) > 0 && (pfd.revents & POLLIN) && in_len < sizeof inq) {
            ssize_t r = read(master, inq + in_len, sizeof inq - in_len);
            if (r > 0) { in_len += (size_t)r; quiet = 0; }
        }
        /* at most PTY_BURST bytes into simavr's 64-byte receive FIFO per slice: the firmware keeps up */
        for (int i = 0; i < PTY_BURST && in_done < in_len; i++) avr_raise_irq(in, inq[in_done++]);
        avr_cycle_count_t until = avr->cycle + PTY_SLICE_CYCLES;
        while (avr->cycle < until) {
            int st = avr_run(avr);
            if (st == cpu_Done || st == cpu_Crashed) { fprintf(stderr, "the firmware stopped (state %d)\n", st); return 1; }
        }
        if (out_count) {
            if (write(master, out_buf, out_count) < 0 && errno != EAGAIN) { perror("pty write"); return 1; }
            out_count = 0;
            quiet = 0;
        } else if (in_done == in_len && quiet < PTY_QUIET_SLICES) {
            quiet++;
        }
    }
    close(keep);
    close(master);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 3 || (strcmp(argv[1], "pil") && strcmp(argv[1], "fil") && strcmp(argv[1], "pty"))) {
        fprintf(stderr, "usage: harness pil|fil|pty FIRMWARE.elf [ADDR:LEN ...]\n");
        return 2;
    }
    int proto = dup(1);
    dup2(2, 1);  /* simavr's own messages go to stderr */
    if (!strcmp(argv[1], "pty")) return pty(make_chip(argv[2], '0'), proto);
    if (!strcmp(argv[1], "pil")) return pil(make_chip(argv[2], '0'), proto);
    uint16_t addr[MAX_DUMP];
    uint8_t len[MAX_DUMP];
    int n = 0;
    if (argc - 3 > MAX_DUMP) { fprintf(stderr, "at most %d ADDR:LEN\n", MAX_DUMP); return 2; }
    for (int i = 3; i < argc; i++, n++) {
        unsigned a, l;
        if (sscanf(argv[i], "%x:%u", &a, &l) != 2 || l > MAX_DUMP_LEN || a + l > DATA_SPACE_END) {
            fprintf(stderr, "bad ADDR:LEN %s\n", argv[i]);
            return 2;
        }
        addr[n] = (uint16_t)a;
        len[n] = (uint8_t)l;
    }
    return fil(make_chip(argv[2], '1'), proto, n, addr, len);
}
