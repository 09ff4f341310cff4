#!/usr/bin/env python3
"""No module imports one that imports it back.

Reads every .rs file under a crate's src/ (test modules after `#[cfg(test)]` and comments left
out), collects the modules each one names through `crate::…`, `super::…` or a child's name, and
fails on any pair that name each other. A folder's mod.rs may re-export its children's items
(`pub use child::Item;`): that is the folder's public face, not a dependency, and is not counted.

Usage: .ci/import-circles.py crates/lapshape/src [more src folders]
"""
import os,re,sys,itertools
root=sys.argv[1] if len(sys.argv)>1 else 'crates/lapshape/src'
mods={}
for d,_,fs in os.walk(root):
    for f in fs:
        if not f.endswith('.rs'): continue
        p=os.path.relpath(os.path.join(d,f),root)
        parts=p[:-3].split('/')
        if parts[-1] in ('mod','lib'): parts=parts[:-1]
        mods[tuple(parts)]=p
def resolve(path):
    # longest prefix that is a module
    for k in range(len(path),0,-1):
        if tuple(path[:k]) in mods: return tuple(path[:k])
    return ()
edges=set()
for m,p in mods.items():
    s=open(os.path.join(root,p)).read()
    s=re.split(r'#\[cfg\(test\)\]',s)[0]
    s=re.sub(r'//.*','',s)
    s=re.sub(r'(?m)^pub use [^;]*;','',s)
    for mt in re.finditer(r'\b(crate|super)((?:::\w+)+)',s):
        base=mt.group(1); rest=mt.group(2).strip(':').split('::')
        if base=='crate': path=rest
        else:
            cur=list(m)
            isdir=p.endswith('mod.rs') or p=='lib.rs'
            parent=cur[:-1]
            path=parent+rest
        t=resolve(path)
        if t and t!=m: edges.add((m,t))
    # use super::{a, b} groups
    for mt in re.finditer(r'\buse (crate|super)::\{([^}]*)\}',s):
        base=mt.group(1)
        for item in mt.group(2).split(','):
            item=item.strip().split('::')[0].strip()
            if not item or item=='self': continue
            path=([] if base=='crate' else list(m)[:-1])+[item]
            t=resolve(path)
            if t and t!=m: edges.add((m,t))
for m,p in mods.items():
    s=open(os.path.join(root,p)).read(); s=re.split(r'#\[cfg\(test\)\]',s)[0]; s=re.sub(r'//.*','',s)
    s=re.sub(r'(?m)^pub use [^;]*;','',s)
    for c in [k for k in mods if len(k)==len(m)+1 and k[:len(m)]==m]:
        if re.search(r'(?<![:\w])%s::'%c[-1], s): edges.add((m,c))
cyc=[(a,b) for (a,b) in edges if (b,a) in edges and a<b]
for a,b in sorted(cyc): print('import circle:', '::'.join(a) or 'crate', '<->', '::'.join(b))
print(f'{root}: {len(cyc)} import circles among {len(mods)} modules')
sys.exit(1 if cyc else 0)
