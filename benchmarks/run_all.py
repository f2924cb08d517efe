"""Every benchmark, side by side with its peers, in one run: ``make bench``."""

import bench_align_csv
import bench_apply
import bench_arun_table1
import bench_clouds
import bench_fit
import bench_multiway
import bench_ransac
import bench_read

if __name__ == "__main__":
    bench_arun_table1.main()
    bench_fit.main()
    bench_align_csv.main()
    bench_apply.main()
    bench_read.main()
    bench_ransac.main()
    bench_clouds.main()
    bench_multiway.main()
