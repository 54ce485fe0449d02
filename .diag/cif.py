import warp as wp, numpy as np
wp.init()
@wp.kernel
def inc(a: wp.array(dtype=int)):
    a[0] = a[0] + 1
d = "cuda"
flag = wp.ones(1, dtype=wp.int32, device=d)
a = wp.zeros(1, dtype=int, device=d)
pts = wp.array(np.random.rand(1000, 3), dtype=wp.vec3, device=d)
grp = wp.zeros(1000, dtype=wp.int32, device=d)
grid = wp.HashGrid(32, 32, 32, device=d); grid.reserve(1000, with_groups=True)
grid.build(pts, 0.1, groups=grp)
def t(name, body):
    try:
        with wp.ScopedCapture(device=d) as c:
            wp.capture_if(flag, on_true=body)
        wp.capture_launch(c.graph); wp.synchronize()
        print(name, "OK")
    except Exception as e:
        print(name, "FAIL", str(e)[:150])
t("kernel", lambda: wp.launch(inc, dim=1, inputs=[a], device=d))
t("grid_nogroups", lambda: grid.build(pts, 0.1))
t("grid_groups", lambda: grid.build(pts, 0.1, groups=grp))
t("memset", lambda: a.zero_())
t("sort", lambda: wp.utils.radix_sort_pairs(wp.zeros(2000, dtype=wp.int32, device=d), wp.zeros(2000, dtype=wp.int32, device=d), 1000))
