/* An LD_PRELOAD library that makes any use of a deleted C++ object fault at once.
 *
 * It replaces C++'s operator new and delete: every object of at most one
 * page gets a page of its own in one reserved region, and its delete
 * removes all access to that page, which is never handed out again. Any
 * later read or write of the object then faults; the handler prints
 *
 *     quarantine: use of a deleted object (offset <n>) in <function> (<library>)
 *
 * and ends the process with status USE_AFTER_DELETE (the function is where
 * the faulting instruction is, from dladdr). A fault elsewhere is left to
 * the default action.
 *
 * Written for tests/integration/test_pythonfmu_teardown.py: when a process
 * that ran a pythonfmu 0.7 FMU exits, the library releases its
 * std::shared_ptr<PyState> twice, first in the C++ static destructor and
 * then in its destructor function finalizePythonInterpreter, which
 * decrements the use count inside the already freed control block.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <ucontext.h>
#include <unistd.h>

#define PAGE 4096
#define PAGES 32768 /* 128 MiB of address space, committed only where used */
#define USE_AFTER_DELETE 86

static unsigned char *region;
static size_t next_page;

static int in_region(const void *p)
{
    return region != NULL && (const unsigned char *)p >= region
           && (const unsigned char *)p < region + (size_t)PAGES * PAGE;
}

static void on_fault(int sig, siginfo_t *info, void *context)
{
    char line[512];
    int len;
    Dl_info where = {0};
    void *pc = (void *)((ucontext_t *)context)->uc_mcontext.gregs[REG_RIP];
    if (!in_region(info->si_addr)) { /* not ours: fault as usual */
        signal(sig, SIG_DFL);
        return;
    }
    dladdr(pc, &where);
    len = snprintf(line, sizeof line,
                   "quarantine: use of a deleted object (offset %zu) in %s (%s)\n",
                   (size_t)((uintptr_t)info->si_addr % PAGE),
                   where.dli_sname ? where.dli_sname : "?", where.dli_fname ? where.dli_fname : "?");
    if (len > 0)
        (void)!write(2, line, (size_t)len);
    _exit(USE_AFTER_DELETE);
}

__attribute__((constructor)) static void start(void)
{
    struct sigaction action;
    void *p = mmap(NULL, (size_t)PAGES * PAGE, PROT_READ | PROT_WRITE,
                   MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p == MAP_FAILED)
        return; /* then every object comes from malloc, as without us */
    region = p;
    memset(&action, 0, sizeof action);
    action.sa_sigaction = on_fault;
    action.sa_flags = SA_SIGINFO;
    sigaction(SIGSEGV, &action, NULL);
}

static void *allocate(size_t n)
{
    void *p;
    if (region != NULL && n <= PAGE) {
        size_t page = __atomic_fetch_add(&next_page, 1, __ATOMIC_RELAXED);
        if (page < PAGES)
            return region + page * PAGE;
    }
    p = malloc(n ? n : 1);
    if (p == NULL)
        abort(); /* operator new may not return NULL */
    return p;
}

static void release(void *p)
{
    if (p == NULL)
        return;
    if (in_region(p))
        mprotect((void *)((uintptr_t)p & ~(uintptr_t)(PAGE - 1)), PAGE, PROT_NONE);
    else
        free(p);
}

/* operator new(std::size_t), new[](std::size_t), delete(void*), delete[](void*),
 * and the sized deletes. */
void *_Znwm(size_t n) { return allocate(n); }
void *_Znam(size_t n) { return allocate(n); }
void _ZdlPv(void *p) { release(p); }
void _ZdaPv(void *p) { release(p); }
void _ZdlPvm(void *p, size_t n) { (void)n; release(p); }
void _ZdaPvm(void *p, size_t n) { (void)n; release(p); }
