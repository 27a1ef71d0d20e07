/* Feasibility probe: the simplified AACAS step of benchmarks/xla_step.py as scalar C.
 *
 * Build and run (one core):
 *   gcc -O3 -march=native -fno-math-errno -o /tmp/step benchmarks/probes/step.c -lm
 *   taskset -c 0 /tmp/step
 * Measures what a compiled, fused kernel with glibc's scalar sin/cos/atan2 gains over
 * the numpy engine. Not part of aacas. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#define PI 3.14159265358979323846
#define TWO (2*PI)
static inline double wrap(double a){ double r=a+PI; r = r<0? r+TWO : (r>=TWO? r-TWO: r); return r-PI; }
void run(int n, int steps, double *ex, double *ey, double *eth, double *ec, double *es,
         double *px, double *py, double *pth, double *pc, double *ps, double *w, double *last, double *gx, double *gy){
  const double ev=4, pv=4, dt=0.01;
  double t=0;
  for(int k=0;k<steps;k++){
#pragma omp simd
    for(int i=0;i<n;i++){
      double dgx=gx[i]-ex[i], dgy=gy[i]-ey[i], dg=sqrt(dgx*dgx+dgy*dgy);
      double ux=dgx/dg, uy=dgy/dg;
      double rx=ex[i]-px[i], ry=ey[i]-py[i], d2=rx*rx+ry*ry, d=sqrt(d2);
      double forward=-(rx*ux+ry*uy);
      double r=fmax(5.0, ev+pv);
      int close=(forward>-1.5)&(d<r);
      int decide=close&(t-last[i]>0.1);
      double vx=pv*pc[i], vy=pv*ps[i];
      double lateral=-(rx*uy-ry*ux), vf=vx*ux+vy*uy, vl=vx*uy-vy*ux;
      double lp=lateral+1.75*vl*(forward/(ev-vf));
      w[i]= decide? (lp>=0?1.0:-1.0): w[i];
      last[i]= close? t: last[i];
      double kk=0.0001+2.0*exp(-d);
      double gamma=kk*(r*r-d2);
      double ox=gamma*rx+w[i]*ry, oy=gamma*ry-w[i]*rx;
      double des=atan2(close?oy:dgy, close?ox:dgx);
      double u=2.0*wrap(des-eth[i]);
      double ex2=ex[i]+ev*ec[i]*dt, ey2=ey[i]+ev*es[i]*dt, eth2=wrap(eth[i]+u*dt);
      double ec2=cos(eth2), es2=sin(eth2);
      double ddx=ex2-px[i], ddy=ey2-py[i], L=0.5*sqrt(ddx*ddx+ddy*ddy);
      double ax=ex2+L*ec2, ay=ey2+L*es2;
      double aim=atan2(ay-py[i], ax-px[i]);
      double up=2.0*wrap(aim-pth[i]);
      double px2=px[i]+pv*pc[i]*dt, py2=py[i]+pv*ps[i]*dt, pth2=wrap(pth[i]+up*dt);
      ex[i]=ex2; ey[i]=ey2; eth[i]=eth2; ec[i]=ec2; es[i]=es2;
      px[i]=px2; py[i]=py2; pth[i]=pth2; pc[i]=cos(pth2); ps[i]=sin(pth2);
    }
    t+=dt;
  }
}
int main(){
  int n=8192, steps=300;
  double *a[14]; for(int j=0;j<14;j++){a[j]=calloc(n,sizeof(double));}
  double *gx=calloc(n,8), *gy=calloc(n,8);
  for(int i=0;i<n;i++){ a[3][i]=1; a[5][i]=20.0*i/n; a[6][i]=-10+20.0*((i*7)%n)/n; a[7][i]=PI; a[8][i]=-1; a[11][i]=-INFINITY; gx[i]=20; }
  struct timespec t0,t1; clock_gettime(CLOCK_MONOTONIC,&t0);
  run(n,steps,a[0],a[1],a[2],a[3],a[4],a[5],a[6],a[7],a[8],a[9],a[10],a[11],gx,gy);
  clock_gettime(CLOCK_MONOTONIC,&t1);
  double s=(t1.tv_sec-t0.tv_sec)+1e-9*(t1.tv_nsec-t0.tv_nsec);
  double chk=0; for(int i=0;i<n;i++) chk+=a[0][i];
  printf("%.1f M episode-steps/s (chk %g)\n", n*(double)steps/s/1e6, chk);
}
