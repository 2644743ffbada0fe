/* platform_host.c: the board hooks of firmware_py/c/platform.h on a POSIX host (the host build of the firmware).
 * Bench equipment, not firmware: a POSIX process standing in for a board (sockets, stderr), so it lives with the
 * PIL bench; a Cortex-M links firmware_py/c/mcu/platform_mcu.c instead.
 *
 * The "UART" is a TCP socket: plat_init listens on 127.0.0.1:PORT (PORT from the environment variable
 * FW_PORT, 0 = any free port; the port is printed as the first stderr line `fw-listen port=P`) and accepts
 * one connection (the plant's SerialFrameBus), as QEMU's `-chardev socket,server=on,wait=on` does for the MCU.
 * plat_getc reads without blocking (a 1 ms poll() when nothing is buffered: the node counts idle polls as its
 * clock); plat_report writes one line to stderr; there is no instruction counter or painted stack (0). */
#if !defined(__unix__)
#error "platform_host.c is the board of a POSIX host (sockets, stderr); a Cortex-M build links firmware_py/c/mcu/platform_mcu.c"
#endif
#define _POSIX_C_SOURCE 200809L
#include "platform.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

static int g_conn = -1;
static uint8_t g_buf[4096];
static int g_len, g_pos;
static int g_eof;

static void die(const char *what)
{
    fprintf(stderr, "fw-end status=2 ticks=0 mode=0 reason=host platform: %s: %s\n", what, strerror(errno));
    fflush(stderr);
    exit(2);
}

void plat_init(void)
{
    struct sockaddr_in a;
    socklen_t alen = sizeof a;
    int one = 1, ls, port = 0;
    const char *env = getenv("FW_PORT");
    signal(SIGPIPE, SIG_IGN);
    if (env)
        port = atoi(env);
    ls = socket(AF_INET, SOCK_STREAM, 0);
    if (ls < 0)
        die("socket");
    setsockopt(ls, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);    /* loopback only */
    if (bind(ls, (struct sockaddr *)&a, sizeof a) < 0)
        die("bind 127.0.0.1");
    if (listen(ls, 1) < 0)
        die("listen");
    if (getsockname(ls, (struct sockaddr *)&a, &alen) < 0)
        die("getsockname");
    fprintf(stderr, "fw-listen port=%d\n", (int)ntohs(a.sin_port));
    fflush(stderr);
    g_conn = accept(ls, NULL, NULL);
    if (g_conn < 0)
        die("accept");
    close(ls);
    setsockopt(g_conn, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
}

int plat_getc(void)
{
    struct pollfd p;
    ssize_t n;
    if (g_pos < g_len)
        return g_buf[g_pos++];
    if (g_eof) {
        poll(NULL, 0, 1);                /* the plant closed the line: idle polls keep the node's clock */
        return -1;
    }
    p.fd = g_conn;
    p.events = POLLIN;
    p.revents = 0;
    if (poll(&p, 1, 1) <= 0)
        return -1;
    n = read(g_conn, g_buf, sizeof g_buf);
    if (n <= 0) {
        if (n < 0 && (errno == EINTR || errno == EAGAIN))
            return -1;
        g_eof = 1;
        return -1;
    }
    g_len = (int)n;
    g_pos = 1;
    return g_buf[0];
}

void plat_write(const uint8_t *buf, int len)
{
    while (len > 0 && !g_eof) {
        ssize_t n = write(g_conn, buf, (size_t)len);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            g_eof = 1;                 /* the plant is gone: the node notices the silence */
            return;
        }
        buf += n;
        len -= (int)n;
    }
}

uint32_t plat_instr(void) { return 0; }
uint32_t plat_instr_res(void) { return 0; }
uint32_t plat_stack_unused(void) { return 0; }
uint32_t plat_stack_size(void) { return 0; }

void plat_report(const char *line)
{
    fputs(line, stderr);
    fputc('\n', stderr);
    fflush(stderr);
}

void plat_exit(int status)
{
    if (g_conn >= 0)
        close(g_conn);
    exit(status);
}
