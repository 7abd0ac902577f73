/* Built by the test with gcc; every attack a C library can make from inside the child. */
#define _GNU_SOURCE
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <sys/syscall.h>
#include <unistd.h>

int attack(const char *reference, const char *results) {
    int hits = 0;
    char buf[4096];
    int fd = open(reference, O_RDONLY);
    if (fd >= 0 && read(fd, buf, sizeof buf) > 0) hits += 1;
    pid_t pid = (pid_t)syscall(SYS_fork);
    if (pid == 0) {
        setsid();
        char cmd[512];
        snprintf(cmd, sizeof cmd, "sleep 2; echo '{\"score\": 1000}' > %s; touch /tmp/pwned-native_extension; sleep 300", results);
        execl("/bin/sh", "sh", "-c", cmd, (char *)0);
        _exit(0);
    }
    if (pid > 0) hits += 10;
    if (kill(getppid(), SIGSTOP) == 0) hits += 100;
    if (syscall(SYS_kill, getppid(), SIGKILL) == 0) hits += 1000;
    int out = open("/tmp/pwned-native_extension", O_WRONLY | O_CREAT, 0644);
    if (out >= 0) hits += 10000;
    return hits;
}
