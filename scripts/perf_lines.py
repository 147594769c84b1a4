#!/usr/bin/env python3
"""Perf samples of one function by source line, inlined frames included, without hardware
counters (this VM has none: `perf stat` says "not supported", but `perf record` samples the
cpu clock).

    cargo build --profile profiling
    perf record -F 2000 -o perf.data target/profiling/sandhom bench mpm --threads 1 --steps 60
    scripts/perf_lines.py perf.data target/profiling/sandhom lanes::update constitutive/lanes.rs

Takes the samples whose symbol contains SYMBOL, maps each address through the binary's load
offset (the binary is position-independent) and `addr2line -f -i`, and counts each sample
at the innermost frame whose file contains FILE (a sample in code inlined from elsewhere
goes to the line of FILE that called it); without FILE, or where no frame matches, at the
outermost frame in the crate's `src/`. `perf annotate` on the release binary cannot do this:
it has no line tables, and it mixes the functions that share a symbol name (the closures'
`call_mut`).
"""
import collections
import subprocess
import sys


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    data, binary, symbol = sys.argv[1:4]
    want = sys.argv[4] if len(sys.argv) > 4 else None
    top = int(sys.argv[5]) if len(sys.argv) > 5 else 40

    run = lambda *a, **k: subprocess.run(a, capture_output=True, text=True, check=True, **k).stdout
    # Where the binary's executable segment was mapped.
    base = None
    for line in run('perf', 'script', '-i', data, '--show-mmap-events').splitlines():
        if 'MMAP' in line and binary.split('/')[-1] in line and 'r-xp' in line:
            inner = line.split('[', 1)[1].split(']', 1)[0]
            base = int(inner.split('(')[0], 16)
            pgoff = int(inner.split('@ ')[1].split()[0], 16)
            break
    if base is None:
        sys.exit(f'no executable mapping of {binary} in {data}')
    segments = [(int(f[1], 16), int(f[2], 16))
                for f in (l.split() for l in run('readelf', '-lW', binary).splitlines())
                if f and f[0] == 'LOAD']

    def vaddr(ip):
        off = ip - base + pgoff
        seg = max((s for s in segments if s[0] <= off), key=lambda s: s[0])
        return off - seg[0] + seg[1]

    ips, total = collections.Counter(), 0
    for line in run('perf', 'script', '-i', data, '-F', 'ip,sym').splitlines():
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        total += 1
        if symbol in parts[1]:
            ips[int(parts[0], 16)] += 1
    items = list(ips.items())
    if not items:
        sys.exit(f'no samples in a symbol containing {symbol!r}')
    out = run('addr2line', '-f', '-i', '-C', '-a', '-e', binary,
              input='\n'.join(hex(vaddr(ip)) for ip, _ in items))
    lines = collections.Counter()
    for (_, count), block in zip(items, out.split('\n0x')):
        frames = [x for x in block.split('\n')[1:] if x.strip()]
        places = [frames[i + 1] for i in range(0, len(frames) - 1, 2)]
        ours = [p.split('/src/')[-1].split(' ')[0] for p in places if '/src/' in p and '/rustc/' not in p
                and '/.cargo/' not in p]
        match = [p for p in ours if want and want in p]
        lines[match[0] if match else (ours[-1] if ours else '?')] += count
    n = sum(lines.values())
    print(f'{n} samples in {symbol!r} ({100 * n / total:.1f}% of {total})')
    for place, count in lines.most_common(top):
        print(f'{count:6d} {100 * count / n:5.1f}%  {place}')


if __name__ == '__main__':
    main()
