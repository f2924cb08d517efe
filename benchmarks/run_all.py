"""Every benchmark, side by side with its peers, in one run: ``make bench``."""

import bench_align_csv
import bench_apply
import bench_arun_table1
import bench_clouds
import bench_fit
import bench_multiway
import bench_pairs_scale
import bench_phase
import bench_ransac
import bench_read
import bench_registration
import bench_scale
import bench_trajectory

if __name__ == "__main__":
    bench_arun_table1.main()
    bench_fit.main()
    bench_align_csv.main()
    bench_apply.main()
    bench_read.main()
    bench_ransac.main()
    bench_clouds.main()
    bench_registration.main()
    bench_phase.main()
    bench_trajectory.main()
    bench_scale.main()
    bench_multiway.main()
    bench_pairs_scale.main()
